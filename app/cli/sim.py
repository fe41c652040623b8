"""``robopcs sim measure | drill``: the simulated cell and fake laser tracker against a running
service (app.adapters.tracker_client); ``robopcs sim nc``: a simulated 840D sl
(app.adapters.nc_simulator)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal, TypeVar

import typer

from app.cli._common import EXIT_DOWN, EXIT_FAILED, EXIT_USAGE, err, fail

if TYPE_CHECKING:  # the simulator's client is imported by the commands that use it
    from app.adapters.tracker_client import TrackerClient

T = TypeVar("T")

app = typer.Typer(help="fake laser-tracker client, simulated NC", no_args_is_help=True)

Scenario = Annotated[
    Literal["li2023", "elm2018"], typer.Option("--scenario", help="simulated cell")
]
Url = Annotated[str, typer.Option("--url", help="service base URL")]
Key = Annotated[
    str | None,
    typer.Option("--key", help="X-API-Key (engineer or admin); default ROBOPCS_ADMIN_KEY"),
]
RobotName = Annotated[
    str | None,
    typer.Option("--robot-name", help="robot to reuse or create (default sim-<scenario>)"),
]
Seed = Annotated[
    int | None,
    typer.Option("--seed", help="tracker noise seed (the true robot is the scenario's)"),
]
Timeout = Annotated[float, typer.Option("--timeout", help="HTTP timeout, s")]


def model_kinds() -> list[str]:
    """Kinds POST /models accepts: every registered model kind (regional-kriging included)."""
    from app.compensation.registry import MODEL_KINDS

    return sorted(MODEL_KINDS)


def _client(
    scenario: str, url: str, key: str | None, seed: int | None, timeout: float
) -> TrackerClient:
    from app.adapters.tracker_client import TrackerClient
    from app.cli._common import resolve_key
    from app.sim.scenarios import get_scenario

    spec = get_scenario(scenario)
    tracker = None if seed is None else replace(spec.tracker, seed=seed)
    return TrackerClient(
        url, resolve_key(key), spec.make_cell(tracker=tracker), spec, timeout_s=timeout
    )


def _run(what: str, fn: Callable[[], T]) -> T:
    """Run ``fn()``; service errors and an unreachable service become one line."""
    import httpx

    try:
        return fn()
    except httpx.TransportError as exc:
        fail(f"sim {what}: cannot reach the service ({type(exc).__name__}: {exc})", EXIT_DOWN)
    except RuntimeError as exc:  # ServiceError, TrainingFailedError, no base frame
        fail(f"sim {what}: {exc}", EXIT_FAILED)


@app.command()
def measure(
    scenario: Scenario,
    url: Url = "http://127.0.0.1:8000",
    key: Key = None,
    robot_name: RobotName = None,
    seed: Seed = None,
    timeout: Timeout = 30.0,
    upload: Annotated[Literal["mixed", "json", "csv"], typer.Option(help="upload format")] = (
        "mixed"
    ),
    region_tools: Annotated[
        Literal["yes", "no"] | None,
        typer.Option(help="calibrate region tools (default: when the scenario has several)"),
    ] = None,
) -> None:
    """Robot, base frame, regions, region tools and campaigns of a scenario."""
    with _client(scenario, url, key, seed, timeout) as client:
        report = _run(
            "measure",
            lambda: client.measure(
                robot_name,
                region_tools=None if region_tools is None else region_tools == "yes",
                upload_format=upload,
            ),
        )
    print(report.markdown())


@app.command()
def drill(
    scenario: Scenario,
    url: Url = "http://127.0.0.1:8000",
    key: Key = None,
    robot_name: RobotName = None,
    seed: Seed = None,
    timeout: Timeout = 30.0,
    region: Annotated[
        list[str] | None, typer.Option(help="drill only this region (repeatable)")
    ] = None,
    uncompensated: Annotated[bool, typer.Option(help="command the desired poses")] = False,
    model_id: Annotated[int | None, typer.Option(help="compensate with this model")] = None,
    model_kind: Annotated[
        str | None,
        typer.Option(
            help="train this kind on the latest fake-tracker campaigns and drill with it: "
            + ", ".join(model_kinds())
        ),
    ] = None,
    tool: Annotated[
        Literal["default", "region", "adjacent"],
        typer.Option(help="with --model-kind: campaigns measured with this tool"),
    ] = "region",
    global_model: Annotated[
        bool | None,
        typer.Option(
            "--global-model/--per-region",
            help="with --model-kind: one model on every region's campaigns (deployable: it is "
            "activated), or one per region (drilled by id, none activated). Default: one "
            "model for regional-kriging (regional inside), one per region otherwise",
            show_default=False,
        ),
    ] = None,
    activate: Annotated[
        bool,
        typer.Option(help="with one model for every drilled region: make it the active model"),
    ] = True,
    params: Annotated[str | None, typer.Option(help="with --model-kind: params as JSON")] = None,
) -> None:
    """Command the test poses (compensated or not) and measure the residuals."""
    from app.sim.tables import SEED_TABLE4_MM

    if sum([uncompensated, model_id is not None, model_kind is not None]) > 1:
        fail("sim drill: give one of --uncompensated, --model-id, --model-kind", EXIT_USAGE)
    kinds = model_kinds()
    if model_kind is not None and model_kind not in kinds:  # before 20 s of drilling
        fail(
            f"sim drill: unknown --model-kind {model_kind!r}; one of {', '.join(kinds)}", EXIT_USAGE
        )
    parsed = None
    if params:
        try:
            parsed = json.loads(params)
        except ValueError as exc:
            fail(f"sim drill: --params is not JSON: {exc}", EXIT_USAGE)
    one_model = global_model if global_model is not None else model_kind == "regional-kriging"

    def reference(which: str) -> dict | None:
        return SEED_TABLE4_MM.get(which) if scenario == "li2023" else None

    with _client(scenario, url, key, seed, timeout) as client:

        def run() -> None:
            client.ensure_robot(robot_name)
            if not client.regions:
                client.define_regions()
            regions = region or None
            base = client.drill(uncompensated=True, regions=regions)
            print(base.markdown(reference("uncompensated")))
            if uncompensated:
                return
            if model_kind is not None:
                report = client.drill_with_models(
                    model_kind, tool=tool, per_region=not one_model, regions=regions, params=parsed
                )
                print()
                print(report.markdown(reference(tool)))
                ids = sorted({r.model_id for r in report.regions if r.model_id is not None})
                if one_model and ids and activate:
                    client.activate_model(ids[0])
                    print(f"\nactivated model {ids[0]} ({model_kind}) for robot {client.robot_id}")
                elif one_model and ids:
                    print(f"\nmodel {ids[0]} trained; activate it with: robopcs activate {ids[0]}")
                else:
                    listed = ", ".join(map(str, ids))
                    err.print(
                        f"sim drill: trained one {model_kind} model per region ({listed}), "
                        "drilled each by id; none is active (a robot has one active model). "
                        "Deploy one model for every region: robopcs sim drill --model-kind "
                        f"{model_kind} --global-model, or robopcs activate ID",
                        markup=False,
                    )
                return
            if model_id is None and client.active_model_id() is None:
                print("\n(no active model: only the uncompensated drill)")
                return
            report = client.drill(model_id, regions=regions)
            print()
            print(report.markdown(None))

        _run("drill", run)


@app.command()
def nc(
    host: Annotated[str, typer.Option(help="address to serve on (0.0.0.0: all)")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="OPC UA port (the NC's default)")] = 4840,
    base: Annotated[int, typer.Option(help="R number of R[B+0]")] = 100,
    length: Annotated[int, typer.Option(help="block length")] = 56,
    program: Annotated[
        Path | None,
        typer.Option(
            help="a marked MPF: once a bridge's watchdog ticks, run its marked holes through "
            "PCS_COMP as PCS_DEMO does (no drilling after a non-zero status)"
        ),
    ] = None,
    wait_alive_s: Annotated[float, typer.Option(help="with --program: wait for the bridge")] = 60.0,
) -> None:
    """A simulated 840D sl: OPC UA server with the NC's R-parameter node ids, PCS_COMP logic."""
    from app.adapters.nc_simulator import cli_main

    code = cli_main(
        host=host, port=port, base=base, length=length, program=program, wait_alive_s=wait_alive_s
    )
    raise typer.Exit(code)
