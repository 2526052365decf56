"""learn.forest: L1 thinning, the Platt-ratio response policy, the bandits, DAgger, the
introspection network, and the bootstrap intervals, on synthetic problems with known answers."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from sklearn.metrics import roc_auc_score
from sklearn.neighbors import KNeighborsRegressor

from f2f.errors import InvalidParameterError
from learn.errors import CheckpointError
from learn.forest.bandit import (
    ContextMap,
    LinearThompson,
    LinUCB,
    regret_exponent,
    run_online,
)
from learn.forest.dagger import dagger
from learn.forest.data import FailureSet, FrameSet
from learn.forest.introspection import (
    Frames,
    IntrospectionConfig,
    Introspector,
    LinearScore,
    TrainConfig,
    embed,
    lead_times,
    train_net,
)
from learn.forest.policies import (
    ConstantPolicy,
    OraclePolicy,
    PerManeuver,
    RandomPolicy,
    SVMPair,
    expected_recovery,
    group_cv_select,
)
from learn.forest.stats import bootstrap_mean, paired_difference, wilson
from learn.forest.thinning import keep_count, l1_thin, l1_thin_groups


# -- thinning (Eq. 1) ----------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 9, 10, 37, 200])
def test_l1_thinning_keeps_ten_percent_and_no_kept_pair_is_closer_than_epsilon(n: int) -> None:
    rng = np.random.default_rng(n)
    # A maneuver's frames: a slow drift with noise, so neighbours are redundant.
    X = np.cumsum(rng.normal(0, 0.1, (n, 32)), axis=0) + rng.normal(0, 0.01, (n, 32))
    th = l1_thin(X, 0.1)
    assert len(th.indices) == keep_count(n, 0.1) == max(1, int(np.ceil(0.1 * n)))
    assert len(set(th.indices.tolist())) == len(th.indices)
    kept = X[th.indices]
    d = np.abs(kept[:, None] - kept[None]).sum(-1)
    off = d[~np.eye(len(kept), dtype=bool)]
    assert (off >= th.epsilon - 1e-9).all()
    if len(kept) > 1:
        # epsilon is tight (a kept pair sits at it) and every dropped frame is within it.
        assert np.isclose(off.min(), th.epsilon)
        to_kept = np.abs(X[:, None] - kept[None]).sum(-1).min(axis=1)
        assert (to_kept <= th.epsilon + 1e-9).all()


def test_l1_thinning_per_group_and_bad_input() -> None:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(95, 8))
    g = np.repeat([0, 1, 2], [50, 30, 15])
    mask = l1_thin_groups(X, g, 0.1)
    assert [int(mask[g == k].sum()) for k in range(3)] == [5, 3, 2]
    with pytest.raises(InvalidParameterError, match="keep ratio"):
        l1_thin(X, 0.0)
    with pytest.raises(InvalidParameterError, match=r"\(n, d\)"):
        l1_thin(X[0], 0.1)


# -- response policies ---------------------------------------------------------------------
BEST = np.array([2, 0, 3, 1])  # the best maneuver of each latent failure cause


def synthetic_failures(n: int, rng: np.random.Generator, frames_per: int = 6):
    """Four latent causes, each with one maneuver that recovers 90% (others 25%); the
    flight executed rotate_left (3) 55% of the time, so p+ alone is biased towards it."""
    d = 8
    cause = rng.integers(0, 4, n)
    x = np.eye(4, d)[cause] * 3.0 + rng.normal(0, 1.0, (n, d))
    p = np.full((n, 4), 0.25)
    p[np.arange(n), BEST[cause]] = 0.9
    rec = rng.random((n, 4)) < p
    executed = rng.choice(4, n, p=[0.15, 0.15, 0.15, 0.55])
    fs = FailureSet(x, rec, np.arange(n) // 20, np.array(["synthetic"] * n), executed)
    rows = np.repeat(np.arange(n), 4 * frames_per)
    arms = np.tile(np.repeat(np.arange(4), frames_per), n)
    fx = x[rows] + rng.normal(0, 0.3, (len(rows), d))
    return fs, FrameSet(fx, rows, arms, rec[rows, arms]), BEST[cause]


@pytest.fixture(scope="module")
def synth():
    rng = np.random.default_rng(0)
    train, frames, _ = synthetic_failures(400, rng)
    test, _, best = synthetic_failures(400, rng)
    return train, frames, test, best


def test_platt_ratio_policy_picks_the_known_best_maneuver(synth) -> None:
    train, frames, test, best = synth
    # The paper's information: one executed maneuver per failure, frames during it.
    pol = SVMPair(C=0.1, executed_only=True).fit(train, frames)
    s = pol.scores(test.x)
    assert s.shape == (len(test), 4) and np.isfinite(s).all()
    ratio_pick = np.argmax(s, axis=1)
    plus_pick = np.argmax(pol.plus.predict_proba(test.x), axis=1)
    assert (ratio_pick == best).mean() >= 0.75
    # p+ alone follows the over-executed maneuver; dividing by p- (Eq. 2) corrects it.
    assert (ratio_pick == best).mean() >= (plus_pick == best).mean() + 0.2
    # With every maneuver's counterfactual frames it is nearly perfect.
    full = SVMPair(C=0.1).fit(train, frames)
    assert (np.argmax(full.scores(test.x), axis=1) == best).mean() >= 0.9


def test_policies_rank_as_expected_on_the_synthetic_problem(synth) -> None:
    train, frames, test, best = synth
    rate = {p.name: expected_recovery(p.fit(train, frames), test).mean()
            for p in (RandomPolicy(), ConstantPolicy(), OraclePolicy(),
                      PerManeuver(C=1.0), SVMPair(C=0.1, source="trigger"))}
    assert rate["oracle"] >= rate["per_maneuver"] > rate["best_constant"]
    assert rate["per_maneuver"] > 0.8 and rate["svm_pair"] > 0.8
    assert 0.3 < rate["random"] < 0.5
    C, table = group_cv_select(lambda c: PerManeuver(C=c), [0.001, 1.0], train, None)
    assert C == 1.0 and table[1.0] > table[0.001]


def test_svm_pair_without_frames_names_the_fix(synth) -> None:
    train = synth[0]
    with pytest.raises(InvalidParameterError, match="maneuver frames"):
        SVMPair().fit(train, None)
    with pytest.raises(InvalidParameterError, match="fit"):
        ConstantPolicy().action_probs(train)


# -- bandits -----------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["linucb", "thompson"])
def test_bandit_regret_is_sublinear_on_a_linear_problem(kind: str) -> None:
    rng = np.random.default_rng(1)
    T, d, k = 4000, 5, 4
    theta = rng.normal(0, 0.2, (k, d))
    X = np.concatenate([rng.normal(0, 1, (T, d - 1)) / 2.0, np.ones((T, 1))], axis=1)
    P = np.clip(0.5 + X @ theta.T, 0.02, 0.98)  # reward probabilities (known: pseudo-regret)
    Y = (rng.random(P.shape) < P).astype(float)
    b = LinUCB(k, d, alpha=0.5) if kind == "linucb" else LinearThompson(k, d, rng)
    run = run_online(b, X, Y, expected=P)
    rand = np.cumsum(P.max(1) - P.mean(1))  # a uniformly random choice: linear regret
    assert run.regret_oracle[-1] < 0.15 * rand[-1]
    assert regret_exponent(run.regret_oracle, start=200) < 0.6
    assert regret_exponent(rand, start=200) > 0.95
    # The later half of the stream adds less regret than the first half.
    half = run.regret_oracle[T // 2 - 1]
    assert run.regret_oracle[-1] - half < 0.7 * half


def test_context_map_is_bounded_with_a_bias_column() -> None:
    x = np.random.default_rng(0).normal(size=(50, 30)) * 100
    cm = ContextMap(k=8).fit(x)
    z = cm(x)
    assert z.shape == (50, cm.dim) == (50, 9)
    assert np.allclose(z[:, -1], 1.0) and np.abs(z[:, :-1]).max() <= 5.0 / np.sqrt(8)


# -- DAgger ------------------------------------------------------------------------------
def test_dagger_recovers_what_behaviour_cloning_loses() -> None:
    """An unstable 1-D plant (s' = 2 s + a) whose expert cancels the state exactly; the
    learner (3-NN) acts on a noisy observation. Cloning the expert's narrow demonstrations
    diverges; DAgger's aggregated on-policy states fix it."""
    A, sensor, horizon = 2.0, 0.03, 40

    def expert(s: float) -> float:
        return -A * s

    def make_rollout(seed: int):
        rng = np.random.default_rng(seed)

        def rollout(act, beta, it):
            obs, lab = [], []
            for _ in range(5):
                s = rng.normal(0, 0.05)
                for _t in range(horizon):
                    obs.append([s])
                    lab.append(expert(s))
                    use_expert = act is None or rng.random() < beta
                    s = A * s + (expert(s) if use_expert else act(s + rng.normal(0, sensor)))
                    if abs(s) > 3:
                        break
            return np.array(obs), np.array(lab)

        return rollout

    def fit(o, lab):
        m = KNeighborsRegressor(3).fit(o, lab)
        return lambda s: float(m.predict([[s]])[0])

    def cost(act) -> float:
        rng = np.random.default_rng(99)
        tot = []
        for _ in range(40):
            s, c = rng.normal(0, 0.05), 0.0
            for t in range(horizon):
                s = A * s + act(s + rng.normal(0, sensor))
                if abs(s) > 3:
                    c += (horizon - t) * 3
                    break
                c += abs(s)
            tot.append(c / horizon)
        return float(np.mean(tot))

    res = dagger(make_rollout(0), fit, iterations=4, beta0=0.5)
    assert res.sizes == [200, 400, 600, 800]
    assert cost(res.policies[0]) > 1.0  # behaviour cloning diverges
    assert cost(res.policy) < 0.1  # DAgger flies like the expert (0.048)
    with pytest.raises(InvalidParameterError):
        dagger(make_rollout(0), fit, iterations=0)


# -- introspection ---------------------------------------------------------------------------
def synthetic_frames(n_seq: int, length: int, rng: np.random.Generator) -> Frames:
    """Textured frames drifting sideways; in a random window of each sequence the frame
    loses its contrast (the failure), labelled on both label columns."""
    imgs, seg, lab = [], [], []
    for q in range(n_seq):
        tex = rng.integers(0, 255, (60, 160, 3)).astype(np.float32)
        a = int(rng.integers(5, length - 10))
        for t in range(length):
            f = tex[:, t : t + 80]
            bad = a <= t < a + 8
            if bad:
                f = 128 + (f - 128) * 0.08
            imgs.append(np.clip(f, 0, 255).astype(np.uint8))
            seg.append(q)
            lab.append([float(bad), float(bad)])
    seg_a = np.array(seg)
    return Frames(np.stack(imgs), Frames.prev_from_segments(seg_a), np.array(lab, np.float32),
                  np.array(["s"] * len(seg)), seg_a)


@pytest.fixture(scope="module")
def introspector(tmp_path_factory):
    rng = np.random.default_rng(0)
    cfg = IntrospectionConfig(channels=(8, 16, 16, 16), fc6=32, feat=16)
    train = synthetic_frames(12, 30, rng)
    net, hist = train_net(train, cfg, TrainConfig(epochs=4, batch=32, lr=3e-3))
    cal = synthetic_frames(6, 30, rng)
    ftr, _ = embed(net, train)
    fcal, _ = embed(net, cal)
    score = LinearScore.fit(ftr, train.labels[:, 1], fcal, cal.labels[:, 1], C=0.1)
    intro = Introspector(net, {"trajectory": score}, "trajectory", {"note": "test"})
    path = intro.save(tmp_path_factory.mktemp("intro") / "introspection.pt")
    return intro, path, hist


def test_an_introspector_trained_again_is_the_same_file(tmp_path) -> None:
    """Its SHA-256 keys the failure datasets it triggers: a wall time in the file (as the
    training seconds were) renamed every one of them after a retraining on the same data."""
    from learn.forest.introspection_fit import fit_introspector

    frames = synthetic_frames(8, 20, np.random.default_rng(3))
    cfg = IntrospectionConfig(channels=(4, 8, 8, 8), fc6=16, feat=8)
    paths = []
    for d in ("a", "b"):
        intro, info = fit_introspector(frames, cfg, TrainConfig(epochs=1, batch=32),
                                       "trajectory", progress=False)
        assert info["train_seconds"] > 0  # still reported, beside the file
        paths.append(intro.save(tmp_path / d / "introspection.pt"))
    assert paths[0].read_bytes() == paths[1].read_bytes()


def test_introspection_net_learns_failure_frames_and_scores_held_out_ones(introspector) -> None:
    intro, _, hist = introspector
    assert len(hist.loss) == 4 and hist.loss[-1] < hist.loss[0]
    test = synthetic_frames(6, 30, np.random.default_rng(5))
    f, probs = embed(intro.net, test)
    assert f.shape == (len(test.images), 32) and probs.shape == (len(test.images), 2)
    s = intro.scores["trajectory"](f)
    assert ((0 <= s) & (s <= 1)).all()
    assert roc_auc_score(test.labels[:, 1], s) > 0.9


def test_introspector_online_matches_batch_and_round_trips(introspector, tmp_path) -> None:
    intro, path, _ = introspector
    test = synthetic_frames(1, 20, np.random.default_rng(7))
    f, _ = embed(intro.net, test)
    batch = intro.scores["trajectory"](f)
    intro.reset()
    online = [intro.push(im)["trajectory"] for im in test.images]
    assert np.allclose(online, batch, atol=1e-5)
    again = Introspector.load(path)
    again.reset()
    assert np.allclose([again.push(im)["trajectory"] for im in test.images], batch, atol=1e-5)
    bad = tmp_path / "x.pt"
    bad.write_bytes(b"not a model")
    with pytest.raises(CheckpointError, match="corrupt"):
        Introspector.load(bad)
    with pytest.raises(CheckpointError, match="no introspection model"):
        Introspector.load(tmp_path / "missing.pt")


def test_a_label_detector_alarms_on_its_own_score_not_the_models_trigger(introspector) -> None:
    from learn.forest.introspection import IntrospectionDetector, LabelDetector

    intro, _, _ = introspector
    test = synthetic_frames(1, 20, np.random.default_rng(7))
    f, _ = embed(intro.net, test)
    own = intro.scores["trajectory"]
    other = LinearScore(-own.w, -own.b, own.a, own.c, threshold=0.5)  # alarms the other way
    det = LabelDetector(intro, other, "other")
    det.reset()
    got = [det.push(im) for im in test.images]
    assert np.allclose(got, other(f), atol=1e-5) and not np.allclose(got, own(f), atol=1e-3)
    assert [det.alarm(s) for s in got] == [bool(s >= 0.5) for s in other(f)]
    base = IntrospectionDetector(intro)  # the same network, the same response features
    th = test.images[:2]
    assert np.array_equal(det.response_features(th), base.response_features(th))
    with pytest.raises(InvalidParameterError, match="fit it on this model's features"):
        LabelDetector(intro, LinearScore(np.zeros(3), 0.0, 1.0, 0.0), "other")


def test_a_label_the_net_was_not_fitted_on_is_scored_both_ways(introspector) -> None:
    from learn.forest.introspection_fit import evaluate_label

    intro, _, _ = introspector
    rng = np.random.default_rng(11)
    train, test = synthetic_frames(10, 30, rng), synthetic_frames(6, 30, rng)
    y_te = test.labels[:, 0].copy()
    y_te[:3] = np.nan  # unknown frames are left out
    res = evaluate_label(intro, test, y_te, train, train.labels[:, 0], windows=(1, 3))
    for key in ("trigger", "svm", "smoothed"):
        assert res[key]["overall"]["n"] == len(y_te) - 3
        assert res[key]["overall"]["roc_auc"] > 0.9
        assert res[key]["lead"]["onsets"] == 6 and "s" in res[key]["per_condition"]
    assert res["svm"]["train_frames"] + res["svm"]["calibration_frames"] == len(train.images)
    # the fitted per-frame score is returned (a flight's trigger) and scores as reported
    feats, _ = embed(intro.net, test)
    sc = LinearScore.from_dict(res["svm"]["score"])
    known = ~np.isnan(y_te)
    assert roc_auc_score(y_te[known], sc(feats)[known]) == pytest.approx(
        res["svm"]["overall"]["roc_auc"])
    assert res["smoothed"]["window"] in (1, 3) and set(res["smoothed"]["selection"]) == {1, 3}
    from learn.forest.smoothing import SmoothedScore

    again = evaluate_label(intro, test, y_te, train, train.labels[:, 0],
                           smoothed=SmoothedScore.from_dict(res["smoothed"]["score"]))
    assert again["smoothed"]["overall"] == res["smoothed"]["overall"]  # a cached fit reused
    one = evaluate_label(intro, test, y_te, train, np.zeros(len(train.images), np.float32))
    assert "skipped" in one["svm"] and "overall" in one["trigger"]


def test_causal_mean_reads_no_later_frame_and_stops_at_segment_starts() -> None:
    from learn.forest.smoothing import CausalMean, causal_mean

    rng = np.random.default_rng(5)
    v = rng.normal(size=40)
    prev = Frames.prev_from_segments(np.repeat([0, 1, 2], [15, 5, 20]))
    m = causal_mean(v, prev, 4)
    starts = {0, 15, 20}
    for t in range(40):  # the mean of this frame and its <= 3 predecessors in the segment
        s0 = max(x for x in starts if x <= t)
        assert m[t] == pytest.approx(v[max(s0, t - 3) : t + 1].mean())
    w = v.copy()
    w[25:] += 100.0  # changing later frames changes nothing before them
    assert np.array_equal(causal_mean(w, prev, 4)[:25], m[:25])
    assert np.array_equal(causal_mean(v, prev, 1), v)
    online, out = CausalMean(4), []  # the online form, reset at each segment start
    for t in range(40):
        if t in starts:
            online.reset()
        out.append(online.push(v[t]))
    assert np.allclose(out, m)
    with pytest.raises(InvalidParameterError, match=">= 1 frame"):
        causal_mean(v, prev, 0)


def test_smoothed_score_chooses_its_window_on_the_calibration_frames() -> None:
    from learn.forest.smoothing import SmoothedScore

    def flights(slow: bool, n: int, rng: np.random.Generator) -> tuple[Any, ...]:
        """Label runs of 24 frames (slow) or i.i.d. frames; a noisy 2-d view of the label."""
        T = 96
        if slow:
            y = np.repeat(rng.random((n, T // 24)) < 0.4, 24, axis=1).ravel()
        else:
            y = rng.random(n * T) < 0.4
        x = y[:, None] * np.array([1.0, 0.5]) + rng.normal(0, 1.5, (n * T, 2))
        return x, y.astype(np.float32), Frames.prev_from_segments(np.repeat(np.arange(n), T))

    rng = np.random.default_rng(2)
    xs, ys, _ = flights(True, 10, rng)
    xc, yc, pc = flights(True, 6, rng)
    slow = SmoothedScore.fit(xs, ys, xc, yc, pc, windows=(1, 4, 16))
    assert slow.window == 16 and slow.selection[16] > slow.selection[1] + 0.1
    # the same training frames, i.i.d. calibration labels: no smoothing is chosen
    xi, yi, pi = flights(False, 6, rng)
    fast = SmoothedScore.fit(xs, ys, xi, yi, pi, windows=(1, 4, 16))
    assert fast.window == 1 and fast.selection[1] > fast.selection[16]
    s = slow(xc, pc)
    assert s.shape == (len(yc),) and 0.0 <= s.min() and s.max() <= 1.0
    assert roc_auc_score(yc, s) == pytest.approx(slow.selection[16])
    back = SmoothedScore.from_dict(slow.to_dict())
    assert np.array_equal(back(xc, pc), s) and back.selection == slow.selection


def test_lead_times_count_frames_before_each_onset() -> None:
    label = np.array([0, 0, 0, 0, 1, 1, 1, 0, 0, 0, 0, 1, 1, 1, 0, 0, 1, 1, 1, 1], float)
    score = np.array([0, 0, .9, .9, .9, .9, 0, 0, 0, 0, 0, 0, .9, .9, 0, 0, 0, 0, 0, 0])
    prev = Frames.prev_from_segments(np.zeros(len(label), int))
    on = lead_times(score, label, prev, threshold=0.5, late=3)
    assert on.lead.tolist() == [2, -1, -4] and on.detected.tolist() == [True, True, False]
    # A segment start is no onset and breaks an alarm run.
    prev2 = Frames.prev_from_segments(np.repeat([0, 1], [3, 17]))
    on2 = lead_times(score, label, prev2, threshold=0.5, late=3)
    assert on2.lead.tolist()[0] == 1


# -- intervals ---------------------------------------------------------------------------
def test_paired_difference_and_cluster_bootstrap() -> None:
    rng = np.random.default_rng(0)
    a = rng.random(300) < 0.7
    b = rng.random(300) < 0.4
    d = paired_difference(a, b, np.random.default_rng(1))
    assert d.lo > 0 and d.lo < d.mean < d.hi
    same = paired_difference(a, a, np.random.default_rng(1))
    assert same.mean == same.lo == same.hi == 0
    g = np.repeat(np.arange(10), 30)
    flat = bootstrap_mean(np.repeat(rng.random(10), 30), np.random.default_rng(2))
    clus = bootstrap_mean(np.repeat(rng.random(10), 30), np.random.default_rng(2), groups=g)
    assert clus.hi - clus.lo > 2 * (flat.hi - flat.lo)  # correlated rows: wider, honestly
    w = wilson(7, 10)
    assert 0.39 < w.lo < 0.40 and 0.89 < w.hi < 0.90


def test_compare_selects_the_learned_policy_on_training_data_and_pairs_on_test(synth) -> None:
    from learn.forest.response_eval import compare

    rng = np.random.default_rng(3)
    train, frames, _ = synthetic_failures(160, rng, frames_per=2)
    test, _, _ = synthetic_failures(160, rng, frames_per=1)
    test = FailureSet(test.x, test.recovered, test.group + 1000, test.condition, test.executed)
    res, learned = compare(train, frames, test, seed=0, bandit_reps=2, grid=(0.01, 1.0))
    assert res["learned"] in res["cv"] and learned is not None
    assert res["paired"]["learned-random"]["lo"] > 0
    assert res["paired"]["learned-best_constant"]["lo"] > 0
    assert res["paired"]["learned-oracle"]["hi"] <= 1e-9
    b = res["bandit"]["linucb"]
    assert len(b["regret_oracle_mean"]) == len(train) + len(test)
    assert res["rates"]["oracle"]["mean"] >= res["rates"]["learned"]["mean"]
    with pytest.raises(Exception, match="share forests"):
        compare(train, frames, train, bandit_reps=1, grid=(0.01,))


def test_bootstrap_auc_resamples_whole_groups() -> None:
    from learn.forest.stats import bootstrap_auc

    rng = np.random.default_rng(0)
    y = np.tile([0, 1], 200)
    s = y + rng.normal(0, 1.0, len(y))
    g = np.repeat(np.arange(20), 20)
    iv = bootstrap_auc(y, s, np.random.default_rng(1), g, reps=300)
    assert iv.lo < iv.mean < iv.hi and 0.7 < iv.mean < 0.8 and iv.n == 400
    one = bootstrap_auc(np.zeros(5), np.arange(5.0), np.random.default_rng(1))
    assert np.isnan(one.mean)
    # two forests, one class each: every resample of whole forests that holds both classes
    # is a coin flip; with one resample drawing the same forest twice, no interval (NaN),
    # not an IndexError
    for seed in range(20):
        r = np.random.default_rng(seed).integers(0, 2, 2)
        if r[0] == r[1]:
            break
    two = bootstrap_auc([0, 0, 1, 1], [0.1, 0.2, 0.8, 0.9], np.random.default_rng(seed),
                        [0, 0, 1, 1], reps=1)
    assert two.mean == 1.0 and np.isnan(two.lo) and np.isnan(two.hi)
