"""Test helpers: an independent DH product and small API shortcuts."""

from __future__ import annotations

import os

import numpy as np
from scipy.spatial.transform import Rotation

HYPOTHESIS_PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "dev")
"""``ci`` (``make test``, CI) or ``dev`` (the default): registered in tests/conftest.py."""


def examples(n: int) -> int:
    """``max_examples`` for a property test that asks for ``n``: all of them under the ``ci``
    profile, a twentieth (at least 10) under ``dev``, for a quick local run."""
    return n if HYPOTHESIS_PROFILE == "ci" else max(10, n // 20)


KR500_DH = dict(
    a=[500.5065, -1300.4225, 54.39, 0, 0, 0],
    d=[1045, 0, 0, -1025.1913, 0, 0],
    alpha=[-90, 0, -90, 90, -90, 180],
    offset=[0, 180, -90, 0, 0, 0],
    direction=[-1, 1, 1, 1, 1, 1],
)
KR500_TOOL = [453.31, 5.21, 384.0, -140.18, -89.99, 140.56]


def _h(rot: Rotation | None = None, t: tuple[float, float, float] = (0, 0, 0)) -> np.ndarray:
    M = np.eye(4)
    if rot is not None:
        M[:3, :3] = rot.as_matrix()
    M[:3, 3] = t
    return M


def pose_matrix(pose: list[float]) -> np.ndarray:
    return _h(Rotation.from_euler("ZYX", pose[3:], degrees=True), tuple(pose[:3]))


def reference_tcp(
    joints_deg: list[float], tool_pose: list[float], dh: dict = KR500_DH
) -> np.ndarray:
    """TCP position from the DH product written out with scipy rotations (independent of
    app.kinematics)."""
    T = np.eye(4)
    for i, q in enumerate(joints_deg):
        theta = dh["direction"][i] * q + dh["offset"][i]
        T = (
            T
            @ _h(Rotation.from_euler("z", theta, degrees=True))
            @ _h(t=(0, 0, dh["d"][i]))
            @ _h(t=(dh["a"][i], 0, 0))
            @ _h(Rotation.from_euler("x", dh["alpha"][i], degrees=True))
        )
    return (T @ pose_matrix(tool_pose))[:3, 3]


def random_joints(n: int, seed: int = 0) -> np.ndarray:
    """Configurations inside the KR500 preset's limits, away from the wrist singularity."""
    rng = np.random.default_rng(seed)
    lo = np.array([-150, -120, -80, -180, 10, -180.0])
    hi = np.array([150, 0, 130, 180, 110, 180.0])
    return lo + rng.random((n, 6)) * (hi - lo)


def make_robot(client, name: str = "kr500", preset: str = "kuka-kr500-2830") -> dict:  # type: ignore[no-untyped-def]
    r = client.post("/api/v1/robots", json={"name": name, "preset": preset})
    assert r.status_code == 201, r.text
    return r.json()


def assert_problem(r, status: int, *fragments: str) -> dict:  # type: ignore[no-untyped-def]
    """The response is problem+json with ``status`` and mentions every fragment."""
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json"), r.headers
    body = r.json()
    assert body["status"] == status and body["title"]
    text = (body.get("detail") or "") + " " + str(body.get("errors") or "")
    for f in fragments:
        assert f in text, f"{f!r} not in {text!r}"
    return body


CONSOLE_DH = dict(  # a slightly different DH: a smooth, realistic error field in joint space
    a=[501.0, -1300.0, 54.8, 0.2, 0, 0],
    d=[1045.4, 0.3, 0, -1024.8, 0.1, 0],
    alpha=[-90.02, 0.01, -89.97, 90.02, -90.01, 180],
    offset=[0.01, 180.02, -90.01, 0.0, 0.02, 0],
    direction=[-1, 1, 1, 1, 1, 1],
)


def smooth_campaign(  # type: ignore[no-untyped-def]
    client, robot_id: int, n: int = 60, name: str = "smooth", seed: int = 11
) -> int:
    """A campaign of ``n`` base-frame points +-10 deg around one configuration, measured on
    CONSOLE_DH with the KR500 tool; returns its id."""
    rng = np.random.default_rng(seed)
    joints = np.array([20.0, -60.0, 70.0, 10.0, 50.0, -20.0]) + rng.uniform(-10, 10, (n, 6))
    c = client.post("/api/v1/campaigns", json={"robot_id": robot_id, "name": name})
    assert c.status_code == 201, c.text
    points = [
        {"joints": list(q), "measured": list(reference_tcp(list(q), KR500_TOOL, CONSOLE_DH))}
        for q in joints
    ]
    r = client.post(
        f"/api/v1/campaigns/{c.json()['id']}/measurements", json={"frame": "base", "points": points}
    )
    assert r.status_code == 201, r.text
    return int(c.json()["id"])


def wait_done(client, url: str, timeout_s: float = 120.0, poll_s: float = 0.2) -> dict:  # type: ignore[no-untyped-def]
    """GET ``url`` (a model or a job, by a TestClient or an httpx.Client) until its status is
    ready or failed; its body then, else an AssertionError after ``timeout_s``."""
    import time

    deadline = time.monotonic() + timeout_s
    while True:
        body = client.get(url).json()
        if body["status"] in ("ready", "failed"):
            return dict(body)
        if time.monotonic() > deadline:
            raise AssertionError(f"{url} still {body['status']} after {timeout_s} s")
        time.sleep(poll_s)


def wait_model(client, model_id: int, timeout_s: float = 120.0) -> dict:  # type: ignore[no-untyped-def]
    """:func:`wait_done` of ``/api/v1/models/{model_id}``."""
    return wait_done(client, f"/api/v1/models/{model_id}", timeout_s)


def trained_model(client, robot_id: int, campaign_id: int, kind: str = "idw") -> dict:  # type: ignore[no-untyped-def]
    """Queue a model and wait (120 s at most) until it is ready or failed."""
    r = client.post(
        "/api/v1/models", json={"robot_id": robot_id, "kind": kind, "campaign_ids": [campaign_id]}
    )
    assert r.status_code == 202, r.text
    return wait_model(client, r.json()["id"])
