"""Fake laser-tracker client: a tracker operator driving a robopcs service over HTTP (httpx).

It plays the people around a real cell: the robot programmer (commands poses on the
controller of a :class:`~app.sim.cell.SimulatedCell`), the tracker operator (measures the
platform targets, the TCP, a 6-DoF probe) and the engineer who uploads campaigns and later
"drills" the test poses through ``/compensate``. Everything the service learns comes through
the HTTP contract (docs/api.md); nothing here reads the database.

Steps (Li et al. 2023, Sec. 2.2-4; ELM paper, "Experimental results"):

1. :meth:`TrackerClient.ensure_robot` reuses a robot by name or creates it from the
   scenario's preset (the controller's model).
2. :meth:`TrackerClient.calibrate_base` measures the three platform targets {P} and posts them
   with the stored P_T_BR: the service fits World_T_BR = World_T_P . P_T_BR.
3. :meth:`TrackerClient.define_regions` posts each region ({TDR} centre, routing angle, box).
4. :meth:`TrackerClient.calibrate_region_tools` (li2023): commands each centre {TDR} with the
   default tool, measures the 6-DoF tool frame World_T_TDR and PUTs it with the joints; the
   service applies eq. 20-21, WR_T_TDR = (World_T_BR . B_T_W(q))^-1 . World_T_TDR.
5. :meth:`TrackerClient.measure_campaigns` runs the sampling plans with the default tool, the
   region's tool and (regions 1 and 3) the adjacent region's tool, uploading world points as
   JSON or CSV.
6. :meth:`TrackerClient.drill` sends each test pose to ``/compensate`` (or not), commands the
   answer on the cell with the default tool, measures it and maps it to the base frame with the
   *stored* World_T_BR: residual = measured - desired (mm, base frame).

Units: mm and degrees at every interface; poses ``[x, y, z, a, b, c]`` with KUKA A, B, C.
Errors from the service raise :class:`ServiceError` carrying the problem+json body. The
results are :mod:`app.sim.reports`, the papers' reference tables :mod:`app.sim.tables`.
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import time
from collections import Counter
from collections.abc import Iterable, Sequence
from typing import Any, Literal

import httpx
import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.kinematics.poses import invert, pose_to_matrix, transform_points
from app.sim.cell import CommandRefusedError, SimulatedCell
from app.sim.reports import (
    BaseCalibration,
    CampaignRecord,
    DrillReport,
    MeasureReport,
    RegionDrill,
    RegionToolReport,
    ToolKind,
    UploadFormat,
)
from app.sim.scenarios import RegionSpec, Scenario, region_seed_joints
from app.sim.tables import SEED_TABLE3_MM, SEED_TABLE4_MM

__all__ = [
    "SEED_TABLE3_MM",
    "SEED_TABLE4_MM",
    "BaseCalibration",
    "CampaignRecord",
    "DrillReport",
    "MeasureReport",
    "RegionDrill",
    "RegionToolReport",
    "ServiceError",
    "TrackerClient",
    "TrainingFailedError",
    "pose_dict",
    "pose_list",
]

POSE_KEYS = ("x", "y", "z", "a", "b", "c")


def pose_dict(pose: ArrayLike) -> dict[str, float]:
    """``[x, y, z, a, b, c]`` -> the API's ``{"x", ..., "c"}`` (mm, deg)."""
    return dict(zip(POSE_KEYS, (float(v) for v in np.asarray(pose, dtype=float)), strict=True))


def pose_list(pose: dict[str, float]) -> list[float]:
    """The API's pose object -> ``[x, y, z, a, b, c]``."""
    return [float(pose[k]) for k in POSE_KEYS]


class ServiceError(RuntimeError):
    """A 4xx/5xx answer: ``status``, the problem+json ``detail``, refusal ``code``, ``errors``."""

    def __init__(self, method: str, url: str, status: int, body: Any, text: str) -> None:
        self.method, self.url, self.status = method, url, status
        self.problem: dict[str, Any] = body if isinstance(body, dict) else {}
        self.detail: str = str(self.problem.get("detail") or self.problem.get("title") or text)
        self.code: str | None = self.problem.get("code")
        self.errors: list[Any] = list(self.problem.get("errors") or [])
        msg = f"{method} {url} -> {status}: {self.detail}"
        if self.code:
            msg += f" [code {self.code}]"
        if self.errors:
            msg += f" errors={self.errors[:3]}"
        super().__init__(msg)


class TrainingFailedError(RuntimeError):
    """A model job ended ``failed`` (or did not finish in time); ``model`` is its last state."""

    def __init__(self, model: dict[str, Any], reason: str) -> None:
        self.model = model
        super().__init__(f"model {model.get('id')} ({model.get('kind')}): {reason}")


def _retry_after_s(r: httpx.Response) -> float:
    """Retry-After of a response in seconds (delay-seconds form; 1 s when absent or a date)."""
    try:
        return max(0.0, float(r.headers.get("Retry-After", "1")))
    except ValueError:
        return 1.0


# -- the client -----------------------------------------------------------------------------
class TrackerClient:
    """Drives a robopcs service at ``url`` with the simulated ``cell`` of ``scenario``.

    ``http`` may be any ``httpx.Client`` (e.g. a Starlette TestClient) instead of a new one.
    The client keeps the robot, regions, region tools and stored base frame it last saw.
    A 429 (the service's rate limit refused the request before applying anything) is sent
    again after its ``Retry-After``, at most ``retry_429`` times and ``max_retry_wait_s`` of
    waiting per request; then it is a :class:`ServiceError` like any other refusal.
    """

    def __init__(
        self,
        url: str,
        api_key: str,
        cell: SimulatedCell,
        scenario: Scenario,
        *,
        timeout_s: float = 30.0,
        http: httpx.Client | None = None,
        retry_429: int = 5,
        max_retry_wait_s: float = 30.0,
    ) -> None:
        self.cell = cell
        self.retry_429 = retry_429
        self.max_retry_wait_s = max_retry_wait_s
        self._sleep = time.sleep
        self.scenario = scenario
        self._own_http = http is None
        self.http = http or httpx.Client(
            base_url=url.rstrip("/"), timeout=httpx.Timeout(timeout_s, connect=5.0)
        )
        self.http.headers["X-API-Key"] = api_key
        self.robot: dict[str, Any] | None = None
        self.regions: dict[str, dict[str, Any]] = {}
        self.world_T_base: NDArray[np.float64] | None = None

    def close(self) -> None:
        if self._own_http:
            self.http.close()

    def __enter__(self) -> TrackerClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- HTTP ---------------------------------------------------------------------------------
    def request(self, method: str, path: str, **kwargs: Any) -> Any:
        """JSON body of a 2xx answer; :class:`ServiceError` (problem+json detail) otherwise
        (after the 429 retries of the class docstring)."""
        waited = 0.0
        for attempt in range(self.retry_429 + 1):
            r = self.http.request(method, path, **kwargs)
            if r.status_code != 429 or attempt == self.retry_429:
                break
            wait = _retry_after_s(r)
            if waited + wait > self.max_retry_wait_s:
                break
            self._sleep(wait)
            waited += wait
        if r.status_code >= 400:
            try:
                body = r.json()
            except ValueError:
                body = None
            raise ServiceError(method, str(r.url), r.status_code, body, r.text[:500])
        return r.json() if r.content else None

    def _robot(self) -> dict[str, Any]:
        if self.robot is None:
            raise RuntimeError("no robot yet: call ensure_robot() first")
        return self.robot

    @property
    def robot_id(self) -> int:
        return int(self._robot()["id"])

    def _spec(self, name: str) -> RegionSpec:
        return self.scenario.region(name)

    # -- 1. robot -----------------------------------------------------------------------------
    def ensure_robot(self, name: str | None = None) -> dict[str, Any]:
        """The robot called ``name`` (default ``sim-<scenario>``; its latest version), created
        from the scenario's preset if missing. A robot of another preset is refused."""
        name = name or f"sim-{self.scenario.name}"
        robots = [r for r in self.request("GET", "/api/v1/robots") if r["name"] == name]
        if robots:
            robot = max(robots, key=lambda r: r["version"])
            if robot.get("preset") not in (None, self.scenario.robot_preset):
                raise ValueError(
                    f"robot {name!r} uses preset {robot['preset']!r}, the scenario "
                    f"{self.scenario.name!r} needs {self.scenario.robot_preset!r}"
                )
        else:
            robot = self.request(
                "POST", "/api/v1/robots", json={"name": name, "preset": self.scenario.robot_preset}
            )
        self.robot = robot
        if robot.get("world_T_base") is not None:
            self.world_T_base = pose_to_matrix(pose_list(robot["world_T_base"]))
        self.regions = {r["name"]: r for r in self.request("GET", self._robot_path("regions"))}
        return robot

    def _robot_path(self, *parts: str) -> str:
        return "/".join([f"/api/v1/robots/{self.robot_id}", *parts])

    # -- 2. base frame ------------------------------------------------------------------------
    def calibrate_base(self) -> BaseCalibration:
        """Measure the platform targets and POST them (World_T_BR = World_T_P . P_T_BR)."""
        m = self.cell.measure_platform_targets()
        row = self.request(
            "POST",
            self._robot_path("base-frame"),
            json={
                "targets_platform": m.targets_platform.tolist(),
                "targets_world": m.targets_world.tolist(),
                "platform_T_base": pose_dict(m.platform_T_base),
            },
        )
        stored = pose_to_matrix(pose_list(row["world_T_base"]))
        self.world_T_base = stored
        true = self.cell.world_T_base
        cos = (np.trace(stored[:3, :3].T @ true[:3, :3]) - 1.0) / 2.0
        return BaseCalibration(
            base_frame=row,
            world_T_base=stored,
            targets_world=m.targets_world,
            error_mm=float(np.linalg.norm(stored[:3, 3] - true[:3, 3])),
            error_deg=float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))),
        )

    def stored_world_T_base(self) -> NDArray[np.float64]:
        """The robot's current World_T_BR as the service stores it (4x4)."""
        robot = self.request("GET", self._robot_path())
        if robot.get("world_T_base") is None:
            raise RuntimeError(f"robot {self.robot_id} has no base frame: run calibrate_base()")
        self.world_T_base = pose_to_matrix(pose_list(robot["world_T_base"]))
        return self.world_T_base

    # -- 3. regions ---------------------------------------------------------------------------
    def define_regions(self) -> dict[str, dict[str, Any]]:
        """POST each scenario region not yet defined (by name); returns name -> RegionOut."""
        existing = {r["name"]: r for r in self.request("GET", self._robot_path("regions"))}
        for spec in self.scenario.regions:
            if spec.name in existing:
                continue
            lo, hi = spec.bounds_mm
            existing[spec.name] = self.request(
                "POST",
                self._robot_path("regions"),
                json={
                    "name": spec.name,
                    "center": pose_dict(spec.center_pose),
                    "max_angle_deg": spec.max_angle_deg,
                    "bounds": {"min": lo.tolist(), "max": hi.tolist()},
                },
            )
        self.regions = existing
        return existing

    # -- 4. region tools (li2023) -------------------------------------------------------------
    def calibrate_region_tools(self, names: Iterable[str] | None = None) -> RegionToolReport:
        """At each region centre {TDR}: command it with the default tool, measure the tool
        frame with the 6-DoF probe and PUT {"joints", "measured_tcp_world"} (eq. 20-21)."""
        if not self.regions:
            self.define_regions()
        tools: dict[str, NDArray[np.float64]] = {}
        joints: dict[str, NDArray[np.float64]] = {}
        frames: dict[str, NDArray[np.float64]] = {}
        for name in names or [s.name for s in self.scenario.regions]:
            spec = self._spec(name)
            q = region_seed_joints(self.cell, spec)
            frame = self.cell.measure_frame(q[None])[0]
            out = self.request(
                "PUT",
                self._robot_path("regions", str(self.regions[name]["id"]), "tool"),
                json={"joints": q.tolist(), "measured_tcp_world": pose_dict(frame)},
            )
            self.regions[name] = out
            tools[name] = np.asarray(pose_list(out["tool"]))
            joints[name], frames[name] = q, frame
        return RegionToolReport(
            default_tool=np.asarray(pose_list(self._robot()["default_tool"])),
            tools=tools,
            joints_deg=joints,
            measured_world=frames,
        )

    def region_tool(self, name: str) -> NDArray[np.float64] | None:
        """The region's current tool as last seen (W_T_T pose) or None."""
        tool = self.regions.get(name, {}).get("tool")
        return None if tool is None else np.asarray(pose_list(tool))

    # -- 5. campaigns -------------------------------------------------------------------------
    def measure_campaign(
        self,
        region: str,
        *,
        tool_region: str | None = None,
        indices: ArrayLike | None = None,
        upload_format: Literal["json", "csv"] = "json",
        tool_kind: ToolKind | None = None,
        run_tag: str | None = None,
    ) -> CampaignRecord:
        """Run ``region``'s sampling plan (rows ``indices``, default all) with the default tool
        (``tool_region`` None) or ``tool_region``'s calibrated tool active, measure every
        reached TCP with the tracker and upload the world points as one campaign."""
        spec = self._spec(region)
        idx = np.arange(len(spec.plan_poses)) if indices is None else np.asarray(indices)
        poses = spec.plan_poses[idx]
        body_tool: str | dict[str, Any]
        kind: ToolKind
        if tool_region is None:
            tool_pose, body_tool, kind = self.cell.default_tool_pose, "default", "default"
        else:
            tool = self.region_tool(tool_region)
            if tool is None:
                raise RuntimeError(f"region {tool_region!r} has no tool: calibrate it first")
            tool_pose, body_tool = tool, {"region_id": self.regions[tool_region]["id"]}
            kind = "region" if tool_region == region else "adjacent"
        kind = tool_kind or kind
        seed = region_seed_joints(self.cell, spec)
        q, codes = self._command(poses, tool_pose, seed)
        ok = np.array([c is None for c in codes])
        q = q[ok]
        labels = tuple(f"{region}-p{i:04d}" for i in idx[ok])
        world = self.cell.measure_tcp(q, tool_pose)

        tag = run_tag or _run_tag()
        name = f"{self.scenario.name} {region} {kind}" + (
            f" ({tool_region} tool)" if kind == "adjacent" else ""
        )
        name = f"{name} {tag}"
        notes = {
            "sim": {
                "scenario": self.scenario.name,
                "region": region,
                "tool": kind,
                "tool_region": tool_region,
                "run": tag,
            }
        }
        campaign = self.request(
            "POST",
            "/api/v1/campaigns",
            json={
                "robot_id": self.robot_id,
                "name": name,
                "tool": body_tool,
                "region_id": self.regions[region]["id"],
                "notes": json.dumps(notes),
            },
        )
        self.upload(campaign["id"], q, world, labels, upload_format)
        stats = self.request("GET", f"/api/v1/campaigns/{campaign['id']}").get("errors")
        return CampaignRecord(
            id=int(campaign["id"]),
            name=name,
            region=region,
            tool_kind=kind,
            tool_region=tool_region,
            tool_pose=np.asarray(tool_pose, dtype=float),
            joints_deg=q,
            measured_world=world,
            labels=labels,
            upload_format=upload_format,
            refused=dict(Counter(c for c in codes if c is not None)),
            errors=stats,
        )

    def upload(
        self,
        campaign_id: int,
        joints_deg: NDArray[np.float64],
        world_mm: NDArray[np.float64],
        labels: Sequence[str],
        upload_format: Literal["json", "csv"],
    ) -> dict[str, Any]:
        """Upload world-frame points as JSON or ``text/csv`` (``repr`` floats: exact)."""
        path = f"/api/v1/campaigns/{campaign_id}/measurements"
        if upload_format == "json":
            body = {
                "frame": "world",
                "points": [
                    {"joints": q, "measured": p, "label": lab}
                    for q, p, lab in zip(
                        joints_deg.tolist(), world_mm.tolist(), labels, strict=True
                    )
                ],
            }
            return self.request("POST", path, json=body)
        buf = io.StringIO()
        buf.write("j1,j2,j3,j4,j5,j6,x,y,z,label\n")
        for q, p, lab in zip(joints_deg.tolist(), world_mm.tolist(), labels, strict=True):
            buf.write(",".join(repr(v) for v in (*q, *p)) + f",{lab}\n")
        return self.request(
            "POST",
            path,
            params={"frame": "world"},
            content=buf.getvalue().encode(),
            headers={"Content-Type": "text/csv"},
        )

    def measure_campaigns(self, upload_format: UploadFormat = "mixed") -> list[CampaignRecord]:
        """The scenario's measurement campaigns (``mixed``: default-tool campaigns as JSON,
        region-tool campaigns as CSV).

        With a train split (elm2018): one default-tool campaign of the training points.
        Otherwise (li2023), per region: the default tool (for the global method), the region's
        own tool if calibrated, and for regions 1, 3, ... the next region's tool (Li et al. 2023,
        Table 4, last row: region 1 with region 2's tool, region 3 with region 4's).
        """
        if not self.regions:
            self.define_regions()
        tag = _run_tag()

        def fmt(kind: str) -> Literal["json", "csv"]:
            if upload_format == "mixed":
                return "json" if kind == "default" else "csv"
            return upload_format

        out: list[CampaignRecord] = []
        if "train" in self.scenario.split:
            spec = self.scenario.regions[0]
            out.append(
                self.measure_campaign(
                    spec.name,
                    indices=self.scenario.split["train"],
                    upload_format=fmt("default"),
                    run_tag=tag,
                )
            )
            return out
        names = [s.name for s in self.scenario.regions]
        for name in names:
            out.append(self.measure_campaign(name, upload_format=fmt("default"), run_tag=tag))
            if self.region_tool(name) is not None:
                out.append(
                    self.measure_campaign(
                        name, tool_region=name, upload_format=fmt("region"), run_tag=tag
                    )
                )
        for i in range(0, len(names) - 1, 2):
            here, adjacent = names[i], names[i + 1]
            if self.region_tool(adjacent) is not None:
                out.append(
                    self.measure_campaign(
                        here, tool_region=adjacent, upload_format=fmt("adjacent"), run_tag=tag
                    )
                )
        return out

    def measure(
        self,
        robot_name: str | None = None,
        *,
        region_tools: bool | None = None,
        upload_format: UploadFormat = "mixed",
    ) -> MeasureReport:
        """The whole measuring day: robot, base frame, regions, region tools (default: when
        the scenario has several regions), campaigns."""
        t0 = time.perf_counter()
        robot = self.ensure_robot(robot_name)
        base = self.calibrate_base()
        regions = self.define_regions()
        if region_tools is None:
            region_tools = len(self.scenario.regions) > 1
        tools = self.calibrate_region_tools() if region_tools else None
        campaigns = self.measure_campaigns(upload_format)
        return MeasureReport(
            scenario=self.scenario.name,
            robot=robot,
            base=base,
            regions=regions,
            tools=tools,
            campaigns=tuple(campaigns),
            seconds=time.perf_counter() - t0,
        )

    def sim_campaigns(self) -> list[dict[str, Any]]:
        """This robot's campaigns made by the fake tracker (``notes.sim`` parsed into ``sim``)."""
        out = []
        for c in self.request("GET", "/api/v1/campaigns", params={"robot_id": self.robot_id}):
            try:
                meta = json.loads(c.get("notes") or "")["sim"]
            except (ValueError, KeyError, TypeError):
                continue
            out.append({**c, "sim": meta})
        return out

    def latest_campaign(self, region: str, tool: ToolKind) -> dict[str, Any] | None:
        """The newest fake-tracker campaign sampling ``region`` with that kind of tool."""
        found = [
            c
            for c in self.sim_campaigns()
            if c["sim"].get("region") == region and c["sim"].get("tool") == tool
        ]
        return max(found, key=lambda c: c["id"]) if found else None

    # -- models -------------------------------------------------------------------------------
    def train_model(
        self,
        kind: str,
        campaign_ids: Sequence[int],
        params: dict[str, Any] | None = None,
        *,
        timeout_s: float = 300.0,
        poll_s: float = 0.2,
    ) -> dict[str, Any]:
        """POST /models (``kind`` passed through as given), wait until ``ready``; raises
        :class:`TrainingFailedError` when the job fails or outlasts ``timeout_s``."""
        queued = self.request(
            "POST",
            "/api/v1/models",
            json={
                "robot_id": self.robot_id,
                "kind": kind,
                "campaign_ids": list(campaign_ids),
                "params": params or {},
            },
        )
        deadline = time.monotonic() + timeout_s
        while True:
            model = self.request("GET", f"/api/v1/models/{queued['id']}")
            if model["status"] == "ready":
                return model
            if model["status"] == "failed":
                raise TrainingFailedError(model, f"training failed: {model.get('error')}")
            if time.monotonic() > deadline:
                raise TrainingFailedError(model, f"not ready after {timeout_s:.0f} s")
            time.sleep(poll_s)

    def activate_model(self, model_id: int) -> dict[str, Any]:
        return self.request("POST", f"/api/v1/models/{model_id}/activate")

    def active_model_id(self) -> int | None:
        try:
            return int(self.request("GET", self._robot_path("active-model"))["model_id"])
        except ServiceError as exc:
            if exc.status == 404 and exc.code == "no_active_model":
                return None
            raise

    # -- 6. drilling --------------------------------------------------------------------------
    def _command(
        self, poses: NDArray[np.float64], tool_pose: ArrayLike | None, seed: ArrayLike
    ) -> tuple[NDArray[np.float64], list[str | None]]:
        """Controller joints (NaN rows where refused) and per pose its refusal code."""
        try:
            return self.cell.command(poses, tool_pose, seed_joints_deg=seed), [None] * len(poses)
        except CommandRefusedError as exc:
            q = self.cell.command(poses, tool_pose, seed_joints_deg=seed, allow_refused=True)
            return q, list(exc.codes)

    def drill(
        self,
        model_id: int | None = None,
        *,
        uncompensated: bool = False,
        regions: Iterable[str] | None = None,
        label: str | None = None,
    ) -> DrillReport:
        """Drill the test poses of ``regions`` (default all).

        Compensated (default): POST /compensate per pose (``model_id`` or the active model,
        ``joints_hint`` = the region's seed joints), command the answer with the default tool.
        ``uncompensated``: command the desired pose itself. Each reached TCP is measured by
        the tracker and mapped to the base frame with the *stored* World_T_BR; a 422 answer
        counts as refused under its code.
        """
        base_T_world = invert(
            self.world_T_base if self.world_T_base is not None else self.stored_world_T_base()
        )
        results = []
        for name in regions or [s.name for s in self.scenario.regions]:
            spec = self._spec(name)
            seed = region_seed_joints(self.cell, spec)
            refused: Counter[str] = Counter()
            desired, commands, hints = [], [], []
            used_model: int | None = None
            for pose in spec.test_poses:
                if uncompensated:
                    desired.append(pose)
                    commands.append(pose)
                    hints.append(seed)
                    continue
                body: dict[str, Any] = {"pose": pose_dict(pose), "joints_hint": seed.tolist()}
                if model_id is not None:
                    body["model_id"] = model_id
                try:
                    ans = self.request("POST", self._robot_path("compensate"), json=body)
                except ServiceError as exc:
                    if exc.status != 422:
                        raise
                    refused[exc.code or "invalid"] += 1
                    continue
                used_model = ans["model_id"]
                desired.append(pose)
                commands.append(pose_list(ans["pose"]))
                hints.append(ans["joints"])
            residuals = np.zeros((0, 3))
            if commands:
                d = np.asarray(desired)
                q, codes = self._command(np.asarray(commands), None, np.asarray(hints))
                for c in codes:
                    if c is not None:
                        refused[f"controller:{c}"] += 1
                ok = np.array([c is None for c in codes])
                measured = transform_points(base_T_world, self.cell.measure_tcp(q[ok]))
                residuals = measured - d[ok, :3]
            results.append(
                RegionDrill(
                    region=name,
                    n_poses=len(spec.test_poses),
                    residuals_mm=residuals,
                    refused=dict(refused),
                    model_id=None if uncompensated else (used_model or model_id),
                )
            )
        if label is None:
            label = (
                "uncompensated"
                if uncompensated
                else (
                    f"compensated (model {model_id})"
                    if model_id is not None
                    else "compensated (active model)"
                )
            )
        return DrillReport(label=label, regions=tuple(results))

    def drill_batch(
        self,
        model_id: int | None = None,
        *,
        hints: bool,
        regions: Iterable[str] | None = None,
        label: str | None = None,
    ) -> DrillReport:
        """Drill the test poses of ``regions`` through one POST /compensate/batch per region,
        with each item's ``joints_hint`` (the region's seed joints) or with none, and command
        every answer in the robot's own configuration (the region's), as a controller whose
        program sets the configuration does. An answer whose joints differ from the commanded
        ones (by more than 1e-3 deg) was solved in another branch: it is counted
        (``other_branch``) and drilled as commanded, so its error shows in the residuals."""
        base_T_world = invert(
            self.world_T_base if self.world_T_base is not None else self.stored_world_T_base()
        )
        results = []
        for name in regions or [s.name for s in self.scenario.regions]:
            spec = self._spec(name)
            seed = region_seed_joints(self.cell, spec)
            items: list[dict[str, Any]] = [
                {"pose": pose_dict(p), "joints_hint": seed.tolist()} if hints else pose_dict(p)
                for p in spec.test_poses
            ]
            body: dict[str, Any] = {"poses": items}
            if model_id is not None:
                body["model_id"] = model_id
            out = self.request("POST", self._robot_path("compensate/batch"), json=body)
            refused: Counter[str] = Counter()
            desired, commands, answered = [], [], []
            used_model: int | None = None
            for pose, item in zip(spec.test_poses, out["results"], strict=True):
                if item.get("error"):
                    refused[item["error"]["code"] or "invalid"] += 1
                    continue
                ans = item["result"]
                used_model = ans["model_id"]
                desired.append(pose)
                commands.append(pose_list(ans["pose"]))
                answered.append(ans["joints"])
            residuals = np.zeros((0, 3))
            other = 0
            if commands:
                d = np.asarray(desired)
                q, codes = self._command(np.asarray(commands), None, seed)
                for c in codes:
                    if c is not None:
                        refused[f"controller:{c}"] += 1
                ok = np.array([c is None for c in codes])
                other = int(np.sum(np.abs(q[ok] - np.asarray(answered)[ok]).max(axis=1) > 1e-3))
                measured = transform_points(base_T_world, self.cell.measure_tcp(q[ok]))
                residuals = measured - d[ok, :3]
            results.append(
                RegionDrill(
                    region=name,
                    n_poses=len(spec.test_poses),
                    residuals_mm=residuals,
                    refused=dict(refused),
                    model_id=used_model or model_id,
                    other_branch=other,
                )
            )
        if label is None:
            label = f"batch, {'hints' if hints else 'no hints'}"
        return DrillReport(label=label, regions=tuple(results))

    def drill_with_models(
        self,
        kind: str,
        *,
        tool: ToolKind = "region",
        per_region: bool = True,
        regions: Iterable[str] | None = None,
        params: dict[str, Any] | None = None,
    ) -> DrillReport:
        """Train ``kind`` on the latest fake-tracker campaigns with ``tool`` and drill.

        ``per_region``: one model per region on that region's campaign (Li et al. 2023's per-region
        experiment), each region drilled with its own model; otherwise one model on all the
        regions' campaigns drilling every region. Regions without such a campaign are skipped.
        """
        names = list(regions or [s.name for s in self.scenario.regions])
        found = {n: c for n in names if (c := self.latest_campaign(n, tool)) is not None}
        names = [n for n in names if n in found]
        if not names:
            raise RuntimeError(f"no fake-tracker campaigns with the {tool} tool: run measure")
        label = f"{kind} on {tool}-tool campaigns" + (" (per region)" if per_region else "")
        if not per_region:
            model = self.train_model(kind, [found[n]["id"] for n in names], params)
            return self.drill(model["id"], regions=names, label=label)
        parts: list[RegionDrill] = []
        for n in names:
            model = self.train_model(kind, [found[n]["id"]], params)
            parts.extend(self.drill(model["id"], regions=[n]).regions)
        return DrillReport(label=label, regions=tuple(parts))


def _run_tag() -> str:
    """A unique, sortable tag for one measuring run (campaign names are unique per robot)."""
    return _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S.%f")
