"""Regionalized kriging (Li et al. 2023, Steps 1-5): routing, per-region kriging, artifacts, Step 5,
CV.

The synthetic scenario is Li et al. 2023's robot: the KR500 preset as the controller's model, the
same robot with perturbed DH rows (a 0.03 deg Hayati beta at axis 2) as the real one, and
three regions whose tools are Table 2's Omega_1..Omega_3. A region's errors are
``fk(actual, q, WR_i) - fk(nominal, q, WR_i)``: the error of the region tool's TCP.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from app.compensation.base import ModelFitError, ModelFormatError, ModelParamError
from app.compensation.crossval import cross_validate_model
from app.compensation.kriging import KrigingModel
from app.compensation.regional import RegionalKrigingModel
from app.compensation.registry import load_model
from app.compensation.routing import (
    RegionSpec,
    RegionTable,
    RoutingError,
    route,
    route_batch,
    step5_command,
    step5_tool_change,
)
from app.kinematics.dh import RobotKinematics, fk_dh
from app.kinematics.poses import geodesic_angle_deg, invert, pose_to_matrix
from app.kinematics.presets import PRESETS

PRESET = PRESETS["kuka-kr500-2830"]
NOMINAL = PRESET.kinematics
T0 = pose_to_matrix(PRESET.default_tool)
# Li et al. 2023, Table 2: W_T_T calibrated in Omega_1..Omega_4 (x, y, z mm; A, B, C deg).
TABLE2 = {
    "omega1": (452.23, -4.71, 383.80, -77.64, -89.91, 76.9224),
    "omega2": (452.03, -3.68, 383.53, -57.3, -89.93, 56.73),
    "omega3": (451.24, -3.32, 386.91, 87.55, -89.86, -87.91),
    "omega4": (450.50, -3.52, 387.70, 128.34, -89.85, -128.74),
}
# Region centre configurations (KUKA axis values, deg), |A5| well away from the wrist
# singularity, and the half-width of each region's sampling box in joint space.
CENTRES = {
    "omega1": (10.0, -70.0, 100.0, 30.0, 50.0, -20.0),
    "omega2": (-15.0, -60.0, 95.0, -40.0, 45.0, 30.0),
    "omega3": (5.0, -80.0, 110.0, 60.0, -50.0, 10.0),
}
HALF_WIDTH_DEG = 8.0
N_PER_REGION = 60


def _actual_robot() -> RobotKinematics:
    rng = np.random.default_rng(7)
    joints = tuple(
        replace(
            j,
            a=j.a + rng.normal(0.0, 0.5),
            d=j.d + rng.normal(0.0, 0.5),
            alpha=j.alpha + rng.normal(0.0, 0.02),
            theta_offset=j.theta_offset + rng.normal(0.0, 0.02),
            beta=0.03 if i == 1 else 0.0,
        )
        for i, j in enumerate(NOMINAL.joints)
    )
    return RobotKinematics(joints=joints, joint_limits_deg=NOMINAL.joint_limits_deg)


ACTUAL = _actual_robot()


def _regions(max_angle_deg: float = 60.0) -> tuple[RegionSpec, ...]:
    out = []
    for rid, (name, qc) in enumerate(CENTRES.items(), start=1):
        tool = pose_to_matrix(TABLE2[name])
        out.append(
            RegionSpec(
                name=name,
                region_id=rid,
                center_T=fk_dh(NOMINAL, np.array(qc), tool),
                max_angle_deg=max_angle_deg,
                bounds_min=None,
                bounds_max=None,
                tool_T=tool,
            )
        )
    return tuple(out)


def _sample(region: RegionSpec, qc, n: int, seed: int):
    rng = np.random.default_rng(seed)
    q = np.asarray(qc) + rng.uniform(-HALF_WIDTH_DEG, HALF_WIDTH_DEG, size=(n, 6))
    p_nom = fk_dh(NOMINAL, q, region.tool_T)[:, :3, 3]
    p_act = fk_dh(ACTUAL, q, region.tool_T)[:, :3, 3]
    return q, p_nom, p_act - p_nom


@pytest.fixture(scope="module")
def scenario():
    regions = _regions()
    data = {
        i: _sample(r, CENTRES[r.name], N_PER_REGION, seed=100 + i) for i, r in enumerate(regions)
    }
    return regions, data


def _pooled(data):
    """Per-region samples stacked, with each sample's region label (``sample_regions``: the
    region ids of ``_regions``, index + 1)."""
    keys = sorted(data)
    q, p, e = (np.concatenate([data[i][k] for i in keys]) for k in range(3))
    labels = np.concatenate([np.full(len(data[i][0]), i + 1) for i in keys])
    return q, p, e, labels


def _fit(regions, data, params=None) -> RegionalKrigingModel:
    q, p, e, labels = _pooled(data)
    return RegionalKrigingModel(params, regions=regions).fit(q, p, e, sample_regions=labels)


@pytest.fixture(scope="module")
def fitted(scenario) -> RegionalKrigingModel:
    regions, data = scenario
    return _fit(regions, data)


# ----------------------------------------------------------------------------- routing


def _reference_route(regions, T):
    """Brute force with scipy rotations: eligible regions, smallest angle, then nearest centre."""
    Rd = Rotation.from_matrix(T[:3, :3])
    angles = np.array(
        [(Rotation.from_matrix(r.center_T[:3, :3]).inv() * Rd).magnitude() for r in regions]
    )
    angles = np.degrees(angles)
    p = T[:3, 3]
    ok = []
    for i, r in enumerate(regions):
        inside = angles[i] <= r.max_angle_deg
        if r.bounds_min is not None:
            inside &= bool(np.all(p >= r.bounds_min) and np.all(p <= r.bounds_max))
        if inside:
            ok.append(i)
    if not ok:
        return -1, float(angles.min())
    best = min(
        ok, key=lambda i: (round(angles[i], 9), np.linalg.norm(p - regions[i].center_T[:3, 3]))
    )
    return best, float(angles[best])


def _random_regions(rng, n: int, max_angle: float) -> list[RegionSpec]:
    centres = pose_to_matrix(
        np.column_stack([rng.uniform(-500, 500, (n, 3)), rng.uniform(-180, 180, (n, 3))])
    )
    return [RegionSpec(f"r{i}", i, centres[i], max_angle, None, None, np.eye(4)) for i in range(n)]


def test_angle_kernel_matches_poses_geodesic_angle() -> None:
    rng = np.random.default_rng(0)
    A = Rotation.random(300, random_state=1).as_matrix()
    axis = rng.normal(size=(300, 3))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    # Small, generic and near-180 deg relative rotations.
    mags = np.concatenate([np.full(100, 1e-7), rng.uniform(0, 180, 100), np.full(100, 179.9999)])
    B = A @ Rotation.from_rotvec(np.radians(mags)[:, None] * axis).as_matrix()
    T_A = np.tile(np.eye(4), (300, 1, 1))
    T_A[:, :3, :3] = A
    T_B = T_A.copy()
    T_B[:, :3, :3] = B
    # Ten centres from each block (small, generic, near-180 deg) against every frame: frame
    # k against its own centre k has the constructed angle, the rest are generic pairs.
    picks = np.r_[0:10, 100:110, 200:210]
    table = RegionTable(
        [RegionSpec(f"r{k}", int(k), T_A[k], 90.0, None, None, np.eye(4)) for k in picks]
    )
    ours = table.angles_deg(T_B)  # (300, 30)
    ref = geodesic_angle_deg(T_A[None, picks], T_B[:, None])
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours[picks, np.arange(len(picks))], mags[picks], rtol=0, atol=1e-9)


def test_route_is_nearest_by_geodesic_angle_within_max_angle() -> None:
    rng = np.random.default_rng(3)
    regions = _random_regions(rng, 5, max_angle=70.0)
    desired = pose_to_matrix(
        np.column_stack([rng.uniform(-500, 500, (300, 3)), rng.uniform(-180, 180, (300, 3))])
    )
    idx, ang = route_batch(regions, desired)
    n_inside = 0
    for k, T in enumerate(desired):
        ref_i, ref_a = _reference_route(regions, T)
        assert idx[k] == ref_i
        assert ang[k] == pytest.approx(ref_a, abs=1e-9)
        if ref_i >= 0:
            n_inside += 1
            assert route(regions, T) == (ref_i, pytest.approx(ref_a, abs=1e-9))
        else:
            with pytest.raises(RoutingError) as err:
                route(regions, T)
            assert err.value.code == "outside_region"
            assert err.value.angle_deg == pytest.approx(ref_a, abs=1e-9)
            centres = np.stack([r.center_T for r in regions])
            nearest = regions[int(np.argmin(geodesic_angle_deg(centres, T)))].name
            assert err.value.nearest == nearest
            assert nearest in err.value.detail
    # Both outcomes were exercised.
    assert 0 < n_inside < len(desired)


def test_route_max_angle_edge_and_refusal_detail() -> None:
    centre = pose_to_matrix([1000.0, 0.0, 1000.0, 30.0, 20.0, -10.0])
    region = RegionSpec("only", 9, centre, 12.5, None, None, np.eye(4))
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for angle, inside in ((12.5 - 1e-6, True), (12.5 + 1e-6, False)):
        T = centre.copy()
        T[:3, :3] = centre[:3, :3] @ Rotation.from_rotvec(np.radians(angle) * axis).as_matrix()
        if inside:
            i, a = route([region], T)
            assert i == 0
            assert a == pytest.approx(angle, abs=1e-9)
        else:
            with pytest.raises(RoutingError) as err:
                route([region], T)
            assert err.value.nearest == "only"
            assert err.value.angle_deg == pytest.approx(angle, abs=1e-9)
            assert "only" in str(err.value)
            assert "max_angle" in str(err.value)
    with pytest.raises(RoutingError, match="no regions"):
        route([], centre)
    idx, ang = route_batch([], centre[None])
    assert idx.tolist() == [-1]
    assert np.isnan(ang[0])


def test_route_ties_go_to_the_nearer_centre_then_the_lower_index() -> None:
    R = pose_to_matrix([0, 0, 0, 45.0, -30.0, 60.0])
    far, near = R.copy(), R.copy()
    far[:3, 3] = [500.0, 0.0, 0.0]
    near[:3, 3] = [100.0, 0.0, 0.0]
    a = RegionSpec("far", 1, far, 20.0, None, None, np.eye(4))
    b = RegionSpec("near", 2, near, 20.0, None, None, np.eye(4))
    desired = R.copy()
    desired[:3, :3] = R[:3, :3] @ Rotation.from_euler("x", 5.0, degrees=True).as_matrix()
    assert route([a, b], desired)[0] == 1
    assert route([b, a], desired)[0] == 0
    # Same centre frame: the first listed wins, in route and route_batch alike.
    c = RegionSpec("twin", 3, near, 20.0, None, None, np.eye(4))
    assert route([b, c], desired)[0] == 0
    assert route([c, b], desired)[0] == 0
    assert route_batch([c, b], np.stack([desired, desired]))[0].tolist() == [0, 0]


def test_route_bounds_filter_the_position() -> None:
    centre = pose_to_matrix([1000.0, 0.0, 800.0, 0.0, 90.0, 0.0])
    lo, hi = np.array([900.0, -100.0, 700.0]), np.array([1100.0, 100.0, 900.0])
    boxed = RegionSpec("boxed", 1, centre, 30.0, lo, hi, np.eye(4))
    tilted = centre.copy()
    tilted[:3, :3] = centre[:3, :3] @ Rotation.from_euler("y", 10.0, degrees=True).as_matrix()
    fallback = RegionSpec("open", 2, tilted, 30.0, None, None, np.eye(4))
    T = centre.copy()
    T[:3, 3] = [1100.0, 100.0, 900.0]  # on the box corner: edges are inside
    assert route([boxed, fallback], T) == (0, pytest.approx(0.0, abs=1e-9))
    T[:3, 3] = [1100.001, 0.0, 800.0]  # just outside: the next region by angle takes it
    assert route([boxed, fallback], T) == (1, pytest.approx(10.0, abs=1e-9))
    with pytest.raises(RoutingError) as err:
        route([boxed], T)
    assert err.value.nearest == "boxed"
    assert "bounds" in err.value.detail


def test_gimbal_lock_orientations_route_by_geodesic_angle_not_by_a_or_c() -> None:
    # Table 2's tools read as region centres: at B ~ -90 deg only A + C matters, so frames
    # with A differing by up to 206 deg are within ~1 deg of each other.
    regions = [
        RegionSpec.from_poses(name, i, (0, 0, 0, *abc[3:]), 0.5, np.zeros(6))
        for i, (name, abc) in enumerate(TABLE2.items())
    ]
    query = np.array([0.0, 0.0, 0.0, 10.0, -89.9, -10.36])  # A + C = -0.36, near omega3
    T = pose_to_matrix(query)
    ref_i, ref_a = _reference_route(regions, T)
    i, a = route(regions, T)
    assert (i, a) == (ref_i, pytest.approx(ref_a, abs=1e-9))
    assert regions[i].name == "omega3"
    assert a < 0.2
    # Comparing A or C would have picked another region, and would call omega3 ~78 deg away.
    by_a = min(range(4), key=lambda k: abs(TABLE2[regions[k].name][3] - query[3]))
    assert regions[by_a].name != "omega3"
    assert abs(TABLE2["omega3"][3] - query[3]) > 70.0


@settings(max_examples=40, deadline=None)
@given(
    a=st.floats(-180, 180),
    b=st.floats(-89.99, -89.0),
    c=st.floats(-180, 180),
    shift=st.sampled_from([-360.0, 0.0, 360.0]),
)
def test_equivalent_abc_triples_route_identically(a: float, b: float, c: float, shift) -> None:
    regions = [
        RegionSpec.from_poses(name, i, (0, 0, 0, *abc[3:]), 3.0, np.zeros(6))
        for i, (name, abc) in enumerate(TABLE2.items())
    ]
    T1 = pose_to_matrix([0, 0, 0, a, b, c])
    T2 = pose_to_matrix([0, 0, 0, a + 180.0 + shift, 180.0 - b, c + 180.0 - shift])
    i1, a1 = route_batch(regions, T1[None])
    i2, a2 = route_batch(regions, T2[None])
    assert i1.tolist() == i2.tolist()
    assert a1[0] == pytest.approx(a2[0], abs=1e-7)


def test_region_spec_validation() -> None:
    with pytest.raises(ValueError, match="max_angle"):
        RegionSpec("x", None, np.eye(4), 0.0, None, None, np.eye(4))
    with pytest.raises(ValueError, match="both"):
        RegionSpec("x", None, np.eye(4), 10.0, np.zeros(3), None, np.eye(4))
    with pytest.raises(ValueError, match="<="):
        RegionSpec("x", None, np.eye(4), 10.0, np.ones(3), np.zeros(3), np.eye(4))
    with pytest.raises(ValueError, match="rotation"):
        RegionSpec("x", None, np.diag([1.0, 1.0, -1.0, 1.0]), 10.0, None, None, np.eye(4))
    bad_row = np.eye(4)
    bad_row[3, 0] = 1.0
    with pytest.raises(ValueError, match="last row"):
        RegionSpec("x", None, np.eye(4), 10.0, None, None, bad_row)
    r = RegionSpec.from_poses("x", 4, [1, 2, 3, 10, 20, 30], 10.0, PRESET.default_tool)
    assert np.array_equal(r.tool_T, T0)
    assert not r.center_T.flags.writeable


# ----------------------------------------------------------------------------- fit / predict


def test_each_region_equals_a_kriging_model_trained_on_its_data_alone(scenario, fitted) -> None:
    regions, data = scenario
    for i, r in enumerate(regions):
        q, p, e = data[i]
        alone = KrigingModel().fit(q, p, e)
        qt, pt, _ = _sample(r, CENTRES[r.name], 25, seed=200 + i)
        at = np.full(len(qt), r.region_id)
        np.testing.assert_allclose(
            fitted.predict(qt, pt, sample_regions=at), alone.predict(qt, pt), atol=1e-12
        )
        np.testing.assert_allclose(
            fitted.predict(qt[0], pt[0], sample_regions=r.region_id), alone.predict(qt[0], pt[0])
        )
        np.testing.assert_allclose(
            fitted.extrapolation_distance(qt, pt, sample_regions=at),
            alone.extrapolation_distance(qt, pt),
        )
        route_i = fitted.routes()[i]
        assert route_i.model.extrapolation_threshold == alone.extrapolation_threshold
        assert route_i.model.training_max_error_mm == alone.training_max_error_mm
        assert (route_i.region, route_i.region_id) == (r.name, r.region_id)
        diag = fitted.diagnostics["regions"][i]
        assert diag["name"] == r.name
        assert diag["n_train"] == N_PER_REGION
        assert [v["kind"] for v in diag["variograms"]] == [v.kind for v in alone.variograms]
        assert route_i.tool_T is r.tool_T
    frames = np.stack([r.center_T for r in regions])
    np.testing.assert_array_equal(fitted.route_batch(frames), route_batch(regions, frames)[0])
    assert [fitted.route(T) for T in frames] == [0, 1, 2]
    all_errors = np.concatenate([data[i][2] for i in range(len(regions))])
    assert fitted.training_max_error_mm == np.linalg.norm(all_errors, axis=1).max()
    assert fitted.n_train == len(all_errors)


def test_region_variograms_are_chosen_by_leave_one_out_unless_wls_is_asked(scenario) -> None:
    regions, data = scenario
    loo = _fit(regions, data)
    wls = _fit(regions, data, {"kriging": {"variogram_fit": "wls"}})
    assert loo.params["kriging"]["variogram_fit"] == "loo"
    for i in range(len(regions)):
        assert loo.diagnostics["regions"][i]["kriging"]["variogram_fit"] == "loo"
        assert wls.diagnostics["regions"][i]["kriging"]["variogram_fit"] == "wls"
        q, p, e = data[i]
        ref = KrigingModel({"variogram_fit": "wls"}).fit(q, p, e)
        assert wls.models[i].variograms == ref.variograms
    with pytest.raises(ModelParamError) as err:
        RegionalKrigingModel({"kriging": {"variogram_fit": "ml"}})
    assert err.value.field == "kriging.variogram_fit"


def test_a_region_without_data_or_with_too_little_is_named(scenario) -> None:
    regions, data = scenario
    with pytest.raises(ModelFitError, match="'omega2'"):
        _fit(regions, {0: data[0], 2: data[2]})
    with pytest.raises(ModelFitError, match="label 8"):
        _fit(regions, {**data, 7: data[0]})
    q, p, e = data[1]
    with pytest.raises(ModelFitError, match=r"'omega2'.*at least 3"):
        _fit(regions, {**data, 1: (q[:2], p[:2], e[:2])})
    with pytest.raises(ModelFitError, match="at least one region"):
        _fit([], data)
    with pytest.raises(ModelFitError, match="sample_regions"):
        RegionalKrigingModel(regions=regions).fit(q, p, e)


def test_params_are_validated_up_front() -> None:
    assert RegionalKrigingModel().params["kriging"]["input"] == "joints"
    with pytest.raises(ModelParamError) as err:
        RegionalKrigingModel({"krigin": {}})
    assert err.value.field == "krigin"
    with pytest.raises(ModelParamError) as err:
        RegionalKrigingModel({"kriging": {"bins": 1}})
    assert err.value.field == "kriging.bins"


def test_predict_refuses_unknown_regions_and_unfitted_models(fitted) -> None:
    with pytest.raises(IndexError):
        fitted.predict(np.zeros(6), None, sample_regions=4)
    with pytest.raises(ValueError, match="sample_regions"):
        fitted.predict(np.zeros(6), None)
    with pytest.raises(RuntimeError, match="not fitted"):
        RegionalKrigingModel().predict(np.zeros(6), None, sample_regions=0)


# ----------------------------------------------------------------------------- artifacts


def test_artifact_round_trip_is_exact_and_self_contained(scenario, fitted) -> None:
    regions, _ = scenario
    boxed = replace(regions[0], bounds_min=np.array([-1e4, -1e4, -1e4]), bounds_max=np.ones(3))
    _, data = scenario
    model = _fit((boxed, *regions[1:]), data, {"kriging": {"variogram_models": ["exponential"]}})
    for original in (fitted, model):
        blob = original.to_bytes()
        back = RegionalKrigingModel.from_bytes(blob)
        also = load_model(blob)
        assert isinstance(also, RegionalKrigingModel)
        for restored in (back, also):
            assert restored.regions == original.regions
            assert restored.params == original.params
            assert restored.diagnostics == original.diagnostics
            assert restored.training_max_error_mm == original.training_max_error_mm
            assert restored.n_train == original.n_train
            for i, r in enumerate(original.regions):
                qt, pt, _ = _sample(r, CENTRES[r.name], 10, seed=300 + i)
                at = np.full(len(qt), r.region_id)
                assert np.array_equal(
                    restored.predict(qt, pt, sample_regions=at),
                    original.predict(qt, pt, sample_regions=at),
                )
                assert (
                    restored.routes()[i].model.extrapolation_threshold
                    == original.routes()[i].model.extrapolation_threshold
                )
    # Bounds survive as given, and their absence as absence.
    assert RegionalKrigingModel.from_bytes(fitted.to_bytes()).regions[0].bounds_min is None
    restored_box = RegionalKrigingModel.from_bytes(model.to_bytes()).regions[0]
    assert np.array_equal(restored_box.bounds_min, boxed.bounds_min)
    assert np.array_equal(restored_box.bounds_max, boxed.bounds_max)
    with pytest.raises(ModelFormatError, match="kriging"):
        RegionalKrigingModel.from_bytes(fitted.models[0].to_bytes())
    with pytest.raises(ModelFormatError):
        RegionalKrigingModel.from_bytes(b"not an artifact")


# ----------------------------------------------------------------------------- Step 5


def _ik(target_T, tool, q0):
    """Joints putting fk_dh(NOMINAL, q, tool) on target_T: scipy least squares from q0."""

    def residual(q):
        T = fk_dh(NOMINAL, q, tool)
        rot = Rotation.from_matrix(target_T[:3, :3].T @ T[:3, :3]).as_rotvec()
        return np.concatenate([T[:3, 3] - target_T[:3, 3], 1000.0 * rot])

    sol = least_squares(residual, q0, xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=200)
    return sol.x


@pytest.mark.parametrize("name", ["omega1", "omega3"])
def test_step5_command_with_the_default_tool_reproduces_the_region_tool_joints(name) -> None:
    WR = pose_to_matrix(TABLE2[name])
    q_true = np.asarray(CENTRES[name]) + np.array([2.0, -1.5, 3.0, -4.0, 2.5, 5.0])
    TD_prime = fk_dh(NOMINAL, q_true, WR)
    command = step5_command(TD_prime, WR, T0)
    # Closed form: the command is where the default tool is at the same joints.
    np.testing.assert_allclose(command, fk_dh(NOMINAL, q_true, T0), atol=1e-9)
    start = q_true + 3.0
    q_region = _ik(TD_prime, WR, start)  # solved with the region tool (the service)
    q_ctrl = _ik(command, T0, start)  # solved with T0 (the controller)
    np.testing.assert_allclose(q_region, q_true, atol=1e-9)
    np.testing.assert_allclose(q_ctrl, q_region, atol=1e-9)
    np.testing.assert_allclose(fk_dh(NOMINAL, q_ctrl), fk_dh(NOMINAL, q_region), atol=1e-9)
    # The controller's region-tool frame lands on TD'.
    np.testing.assert_allclose(fk_dh(NOMINAL, q_ctrl, WR), TD_prime, atol=1e-9)
    # Batched, and the identity when the region tool is the default tool.
    both = step5_command(np.stack([TD_prime, TD_prime]), WR, T0)
    np.testing.assert_allclose(both[1], command, atol=1e-12)
    np.testing.assert_allclose(step5_command(TD_prime, T0, T0), TD_prime, atol=1e-9)
    np.testing.assert_allclose(TD_prime @ step5_tool_change(WR, T0), command, atol=1e-9)
    np.testing.assert_allclose(step5_tool_change(WR, T0), invert(WR) @ T0, atol=1e-12)


def test_steps_3_to_5_land_the_real_tcp_on_the_desired_position(fitted) -> None:
    # Step 3: route; Step 4: fixed point c + e(q(c)) = p with the region tool; Step 5: command.
    i_expected, name = 0, "omega1"
    WR = fitted.regions[i_expected].tool_T
    q_d = np.asarray(CENTRES[name]) + np.array([1.0, 2.0, -1.5, 2.0, -1.0, 3.0])
    TD = fk_dh(NOMINAL, q_d, WR)  # a desired frame inside the region's data cloud
    p = TD[:3, 3]
    i = fitted.route(TD)
    assert i == i_expected
    c, q = p.copy(), q_d.copy()
    for _ in range(30):
        T = TD.copy()
        T[:3, 3] = c
        q = _ik(T, WR, q)
        c_new = p - fitted.predict(q, c, sample_regions=i + 1)
        step = np.linalg.norm(c_new - c)
        c = c_new
        if step < 1e-8:
            break
    TD_prime = TD.copy()
    TD_prime[:3, 3] = c
    q_star = _ik(TD_prime, WR, q)
    q_ctrl = _ik(step5_command(TD_prime, WR, T0), T0, q)
    np.testing.assert_allclose(q_ctrl, q_star, atol=1e-9)
    reached = fk_dh(ACTUAL, q_ctrl, WR)[:3, 3]
    # actual - p = e_true(q*) - e_hat(q*): what is left is the kriging error at q*.
    e_true = reached - fk_dh(NOMINAL, q_star, WR)[:3, 3]
    e_hat = fitted.predict(q_star, c, sample_regions=i + 1)
    np.testing.assert_allclose(reached - p, e_true - e_hat, atol=1e-6)
    uncompensated = np.linalg.norm(fk_dh(ACTUAL, q_d, WR)[:3, 3] - p)
    assert uncompensated > 0.5
    assert np.linalg.norm(reached - p) < 0.1 * uncompensated


# ----------------------------------------------------------------------------- cross-validation


def _cv(regions, data, **kw):
    q, p, e, labels = _pooled(data)
    model = RegionalKrigingModel(regions=regions)
    cv = cross_validate_model(model, q, p, e, sample_regions=labels, **kw)
    return cv.to_dict({r.region_id: r.name for r in regions})


def test_cross_validation_per_region_and_pooled(scenario) -> None:
    """Folds are drawn within each region: each region's held-out residuals equal the CV of a
    kriging model on that region's data alone (same seed)."""
    regions, data = scenario
    cv = _cv(regions, data, k=5, seed=4)
    residuals = []
    for i, r in enumerate(regions):
        q, p, e = data[i]
        ref = cross_validate_model(KrigingModel(), q, p, e, k=5, seed=4)
        want = {key: v for key, v in ref.to_dict().items() if key not in ("k", "seed")}
        assert cv["regions"][r.name] == pytest.approx(want)
        residuals.append(ref.residuals_mm)
        # Kriging explains most of a smooth kinematic error field (baseline = no compensation).
        assert ref.mean_mm < 0.2 * ref.baseline_mean_mm
    res = np.concatenate(residuals)
    assert cv["n"] == len(res) == len(regions) * N_PER_REGION
    assert cv["mean_mm"] == pytest.approx(res.mean(), rel=1e-12)
    assert cv["max_mm"] == pytest.approx(res.max(), rel=1e-12)
    assert cv["rms_mm"] == pytest.approx(np.sqrt(np.mean(res**2)), rel=1e-12)
    assert cv["mean_mm"] < cv["baseline_mean_mm"]
    with pytest.raises(ModelFitError, match="'omega1'"):
        _cv(regions, {1: data[1], 2: data[2]})


def test_regional_covariance_is_each_regions_kriging_and_one_calibration(scenario) -> None:
    from app.compensation.crossval import calibrate_uncertainty, cross_validate_model

    regions, data = scenario
    model = _fit(regions, data)
    q, p, e, labels = _pooled(data)
    cov = model.predict_cov(q[:6], p[:6], sample_regions=labels[:6])
    assert cov.shape == (6, 3, 3)
    for k in range(6):
        sub = model.models[model._route_of[int(labels[k])]]
        # mm^2: k^T K^-1 k cancels to ~1e-9 mm^2 near a sample (K is ill conditioned)
        np.testing.assert_allclose(cov[k], sub.predict_cov(q[k], p[k]), rtol=1e-6, atol=1e-8)
    cv = cross_validate_model(model.clone(), q, p, e, k=3, sample_regions=labels, uncertainty=True)
    cal = calibrate_uncertainty(model, cv)
    assert all(m.uncertainty["scale"] == cal.scale for m in model.models)
    back = RegionalKrigingModel.from_bytes(model.to_bytes())
    np.testing.assert_allclose(
        back.predict_cov(q[:6], p[:6], sample_regions=labels[:6]),
        model.predict_cov(q[:6], p[:6], sample_regions=labels[:6]),
    )
    assert back.uncertainty == model.uncertainty
