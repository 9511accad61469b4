"""Kalman filter: batched block steps equal the 8-d textbook equations; NSA scales R by 1 - c."""

import numpy as np
import pytest

from croptrack import kalman

F = np.eye(8)
F[:4, 4:] = np.eye(4)
H = np.eye(4, 8)


def _track(h=100.0):
    mean, cov = kalman.initiate(np.array([[50.0, 60.0, 0.5, h]]))
    mean[0, 4:] = [2.0, -1.0, 0.001, 0.5]
    return kalman.multi_predict(mean, cov)


def _closed_form(mean, cov8, z, r):
    """One Kalman correction written out on 8 x 8 matrices: K = P H^T (H P H^T + R)^-1."""
    s = H @ cov8 @ H.T + r
    k = cov8 @ H.T @ np.linalg.inv(s)
    return mean + k @ (z - H @ mean), (np.eye(8) - k @ H) @ cov8


def test_initiate_uses_bytetrack_noise():
    mean, cov = kalman.initiate(np.array([[10.0, 20.0, 0.5, 80.0]]))
    assert mean[0].tolist() == [10, 20, 0.5, 80, 0, 0, 0, 0]
    # 2 * (1/20) * 80 = 8 px; 10 * (1/160) * 80 = 5 px/frame.
    std = np.sqrt(np.diag(kalman.full_covariance(cov)[0]))
    np.testing.assert_allclose(std, [8, 8, 1e-2, 8, 5, 5, 1e-5, 5])


def test_predict_is_f_p_ft_plus_q():
    mean, cov = kalman.initiate(np.array([[10.0, 20.0, 0.5, 80.0]]))
    mean[0, 4:6] = [3.0, -2.0]
    new_mean, new_cov = kalman.multi_predict(mean, cov)
    assert new_mean[0, :2].tolist() == [13.0, 18.0]
    q = np.diag(np.array([4, 4, 1e-2, 4, 0.5, 0.5, 1e-5, 0.5]) ** 2)
    p8 = kalman.full_covariance(cov)[0]
    np.testing.assert_allclose(kalman.full_covariance(new_cov)[0], F @ p8 @ F.T + q)
    # twice, so that the value-velocity covariance is non-zero going in
    again = kalman.multi_predict(new_mean, new_cov)[1]
    h = new_mean[0, 3]  # Q follows the predicted height
    q2 = np.diag(np.array([h / 20, h / 20, 1e-2, h / 20, h / 160, h / 160, 1e-5, h / 160]) ** 2)
    np.testing.assert_allclose(kalman.full_covariance(again)[0], F @ (F @ p8 @ F.T + q) @ F.T + q2)


def test_aspect_noise_sets_how_fast_the_aspect_follows_the_boxes():
    # Only the aspect's process variance changes: 0.1^2 instead of ByteTrack's 0.01^2.
    mean, cov = kalman.initiate(np.array([[10.0, 20.0, 0.5, 80.0]]))
    slow = kalman.multi_predict(mean, cov)[1]
    fast = kalman.multi_predict(mean, cov, aspect_std=0.1)[1]
    np.testing.assert_allclose((fast - slow)[0, kalman.VAR], [0, 0, 0.1**2 - 0.01**2, 0])
    assert (fast - slow)[0, kalman.COV :].tolist() == [[0] * 4, [0] * 4]
    # Then the aspect measured as 0.7 (NSA off): var 1e-4 + 1e-2 against R = 1e-2 gives the
    # gain 0.0101 / 0.0201 = 0.5025 (0.7 -> 0.6005); with 0.01, 0.0002 / 0.0102 (0.5039).
    z = np.array([[10.0, 20.0, 0.7, 80.0]])
    for std, expected in ((0.1, 0.5 + 0.2 * 0.0101 / 0.0201), (0.01, 0.5 + 0.2 * 0.0002 / 0.0102)):
        m, c = kalman.multi_predict(mean, cov, aspect_std=std)
        np.testing.assert_allclose(kalman.multi_update(m, c, z)[0][0, 2], expected)


@pytest.mark.parametrize("score", [0.0, 0.3, 0.9, 1.0])
def test_nsa_update_equals_closed_form(score):
    mean, cov = _track()
    z = np.array([[53.0, 58.0, 0.52, 104.0]])
    new_mean, new_cov = kalman.multi_update(mean, cov, z, np.array([score]), nsa="paper")
    h = mean[0, 3]
    r = np.diag(np.array([h / 20, h / 20, 0.1, h / 20]) ** 2) * (1.0 - score)  # R' = (1 - c) R
    exp_mean, exp_cov = _closed_form(mean[0], kalman.full_covariance(cov)[0], z[0], r)
    np.testing.assert_allclose(new_mean[0], exp_mean, atol=1e-9)
    np.testing.assert_allclose(kalman.full_covariance(new_cov)[0], exp_cov, atol=1e-9)


def test_nsa_edge_scores():
    mean, cov = _track()
    z = np.array([[53.0, 58.0, 0.52, 104.0]])
    plain = kalman.multi_update(mean, cov, z)
    zero = kalman.multi_update(mean, cov, z, np.array([0.0]), nsa="paper")
    one = kalman.multi_update(mean, cov, z, np.array([1.0]), nsa="paper")
    # Score 0: no confidence, the plain filter. Score 1: no measurement noise, the state
    # jumps onto the measurement and its measured part has no uncertainty left.
    np.testing.assert_allclose(zero[0], plain[0])
    np.testing.assert_allclose(one[0][0, :4], z[0], atol=1e-9)
    np.testing.assert_allclose(kalman.full_covariance(one[1])[0, :4, :4], 0.0, atol=1e-9)
    # A confident detection pulls the state closer to itself than an unsure one.
    half = kalman.multi_update(mean, cov, z, np.array([0.5]), nsa="paper")
    assert abs(half[0][0, 0] - 53.0) < abs(plain[0][0, 0] - 53.0)


def test_reference_nsa_scales_std_by_inverse_score():
    mean, cov = _track()
    z = np.array([[53.0, 58.0, 0.52, 104.0]])
    got = kalman.multi_update(mean, cov, z, np.array([0.05]), nsa="reference")
    h = mean[0, 3]
    r = np.diag((np.array([h / 20, h / 20, 0.1, h / 20]) / 0.1) ** 2)  # 1 / max(0.05, 0.1)
    exp_mean, _ = _closed_form(mean[0], kalman.full_covariance(cov)[0], z[0], r)
    np.testing.assert_allclose(got[0][0], exp_mean, atol=1e-9)


def test_batched_equals_one_at_a_time():
    rng = np.random.default_rng(0)
    z0 = np.column_stack(
        [
            rng.uniform(0, 500, 6),
            rng.uniform(0, 500, 6),
            rng.uniform(0.4, 1.5, 6),
            rng.uniform(20, 200, 6),
        ]
    )
    mean, cov = kalman.multi_predict(*kalman.initiate(z0))
    z = z0 + rng.normal(size=z0.shape)
    scores = rng.uniform(0.1, 0.95, 6)
    batch = kalman.multi_update(mean, cov, z, scores, nsa="paper")
    for i in range(6):
        one = kalman.multi_update(
            mean[i : i + 1], cov[i : i + 1], z[i : i + 1], scores[i : i + 1], nsa="paper"
        )
        np.testing.assert_allclose(batch[0][i], one[0][0])
        np.testing.assert_allclose(batch[1][i], one[1][0])


def test_box_conversions_round_trip():
    boxes = np.array([[10.0, 20.0, 50.0, 100.0]])
    xyah = kalman.xyxy_to_xyah(boxes)
    assert xyah[0].tolist() == [30.0, 60.0, 0.5, 80.0]
    np.testing.assert_allclose(kalman.xyah_to_xyxy(xyah), boxes)


def test_nsa_without_scores_is_an_error():
    mean, cov = _track()
    with pytest.raises(ValueError, match="scores"):
        kalman.multi_update(mean, cov, mean[:, :4], None, nsa="paper")


def test_gating_distance_is_variance_scaled_squared_residual():
    mean, cov = _track()
    z = mean[:, :4] + np.array([[3.0, -4.0, 0.0, 0.0]])
    d2 = kalman.gating_distance(mean, cov, z)
    h = mean[0, 3]
    var_x = cov[0, kalman.VAR, 0] + (h / 20) ** 2
    var_y = cov[0, kalman.VAR, 1] + (h / 20) ** 2
    assert d2.shape == (1, 1)
    assert d2[0, 0] == pytest.approx(9.0 / var_x + 16.0 / var_y)


def test_warp_moves_prediction_by_a_hand_computed_affine():
    # Rotation by 90 degrees, scale 2, shift (10, 5): centre (100, 50) -> (-2*50 + 10, 2*100 + 5).
    mean, cov = kalman.initiate(np.array([[100.0, 50.0, 0.5, 40.0]]))
    mean[0, 4:] = [2.0, 1.0, 0.0, 0.5]
    affine = np.array([[0.0, -2.0, 10.0], [2.0, 0.0, 5.0], [0.0, 0.0, 1.0]])
    moved, moved_cov = kalman.warp(mean, cov, affine)
    # velocity (2, 1) -> (-2, 4); height and its velocity x2; aspect ratio kept.
    assert moved[0].tolist() == pytest.approx([-90.0, 205.0, 0.5, 80.0, -2.0, 4.0, 0.0, 1.0])
    # x-y blocks scale by s^2 = 4, the height's too, the aspect ratio's not at all.
    np.testing.assert_allclose(moved_cov[0][:, :2], 4 * cov[0][:, :2])
    np.testing.assert_allclose(moved_cov[0][:, 2], cov[0][:, 2])
    np.testing.assert_allclose(moved_cov[0][:, 3], 4 * cov[0][:, 3])


def test_a_shift_warp_moves_only_the_centres_as_the_general_path_does():
    mean, cov = kalman.initiate(np.array([[100.0, 50.0, 0.5, 40.0], [7.0, 9.0, 2.0, 3.0]]))
    mean[:, 4:] = [[2.0, 1.0, 0.0, 0.5], [-1.0, 0.0, 0.01, 0.0]]
    shift = np.array([[1.0, 0.0, 12.5], [0.0, 1.0, -4.0], [0.0, 0.0, 1.0]])
    moved, moved_cov = kalman.warp(mean, cov, shift)
    assert moved[:, :2].tolist() == [[112.5, 46.0], [19.5, 5.0]]
    np.testing.assert_array_equal(moved[:, 2:], mean[:, 2:])
    np.testing.assert_array_equal(moved_cov, cov)
    # the general (homography) path gives the same for a near-identity linear part
    almost = shift.copy()
    almost[0, 0] = 1.0 + 1e-12
    general, general_cov = kalman.warp(mean, cov, almost)
    np.testing.assert_allclose(general, moved, rtol=1e-9)
    np.testing.assert_allclose(general_cov, cov, rtol=1e-9)


def test_warp_with_a_homography_maps_the_centre_projectively():
    mean, cov = kalman.initiate(np.array([[300.0, 200.0, 1.0, 50.0], [10.0, 20.0, 1.0, 30.0]]))
    h = np.array([[1.01, 0.02, 5.0], [-0.01, 0.99, -3.0], [1e-5, 2e-5, 1.0]])
    moved, _ = kalman.warp(mean, cov, h)
    for (x, y), (u, v) in zip(mean[:, :2], moved[:, :2], strict=True):
        w = h[2] @ [x, y, 1.0]
        assert u == pytest.approx((h[0] @ [x, y, 1.0]) / w)
        assert v == pytest.approx((h[1] @ [x, y, 1.0]) / w)
    identity, _ = kalman.warp(mean, cov, np.eye(3))
    np.testing.assert_array_equal(identity, mean)


def test_noise_scale_multiplies_the_position_and_velocity_noise_of_x_y_h():
    mean, cov = kalman.initiate(np.array([[10.0, 20.0, 0.5, 80.0]]))
    plain = kalman.multi_predict(mean, cov, aspect_std=0.1)[1]
    doubled = kalman.multi_predict(mean, cov, aspect_std=0.1, noise_scale=2.0)[1]
    # h = 80: position std 4 px -> 8 px (variance +48), velocity 0.5 -> 1 px/frame (+0.75);
    # the aspect ratio's noise is aspect_noise's alone.
    np.testing.assert_allclose((doubled - plain)[0, kalman.VAR], [48, 48, 0, 48])
    np.testing.assert_allclose((doubled - plain)[0, kalman.VEL_VAR], [0.75, 0.75, 0, 0.75])
    assert (doubled - plain)[0, kalman.COV].tolist() == [0] * 4


def test_normalised_innovation_divides_the_residual_by_its_predicted_std():
    mean, cov = kalman.initiate(np.array([[10.0, 20.0, 0.5, 80.0]]))
    # variance 8^2 (initial spread) + 4^2 (measurement noise, h / 20) = 80 in x and y
    z = np.array([[10.0 + 2 * np.sqrt(80), 20.0 - np.sqrt(80), 0.6, 81.0]])
    np.testing.assert_allclose(kalman.normalised_innovation(mean, cov, z), [[2.0, -1.0]])


def test_noise_scale_integrates_the_correlation_of_consecutive_innovations():
    noise = kalman.NoiseScale(rate=0.1, min_scale=0.25, max_scale=4.0)
    assert noise.scale == 1.0
    noise.observe(np.array([[1.0, 0.0]]), np.array([[1.0, 0.0]]))  # correlation 1 / 1
    np.testing.assert_allclose(noise.log_scale, 0.1)
    noise.observe(np.array([[1.0, 0.0]]), np.array([[-1.0, 0.0]]))
    # sums forget 2 %: products 0.98 - 1 = -0.02, squares 0.98 + 1 = 1.98
    np.testing.assert_allclose(noise.log_scale, 0.1 - 0.1 * 0.02 / 1.98)
    noise.observe(np.empty((0, 2)), np.empty((0, 2)))  # nothing matched twice: no change
    noise.observe(np.zeros((1, 2)), np.zeros((1, 2)))  # exact prediction: no information
    np.testing.assert_allclose(noise.log_scale, 0.1 - 0.1 * 0.02 / 1.98)
    noise.observe(np.array([[np.nan, 1.0]]), np.array([[np.inf, 1.0]]))  # degenerate: ignored
    np.testing.assert_allclose(noise.log_scale, 0.1 - 0.1 * 0.02 / 1.98)


@pytest.mark.parametrize("sign, bound", [(1.0, 4.0), (-1.0, 0.25)])
def test_noise_scale_stays_within_its_bounds(sign, bound):
    noise = kalman.NoiseScale(rate=0.1, min_scale=0.25, max_scale=4.0)
    for _ in range(100):  # log 4 / 0.1: the bound is reached after 14 frames
        noise.observe(np.array([[1.0, 1.0]]), np.array([[sign, sign]]))
    np.testing.assert_allclose(noise.scale, bound)


def test_noise_scale_with_rate_zero_is_bytetracks_fixed_noise():
    noise = kalman.NoiseScale(rate=0.0, min_scale=0.25, max_scale=4.0)
    noise.observe(np.array([[1.0, 1.0]]), np.array([[1.0, 1.0]]))
    assert noise.scale == 1.0
