"""``f2f bench paper2``: the second paper's Figs. 7-8 (learned failure response, distance
between interventions) from one command (:mod:`bench.bench_paper2`)."""
