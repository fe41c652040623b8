"""``robopcs campaigns list | show`` and ``robopcs import FILE --campaign ID``."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Literal

import typer
from rich.progress import BarColumn, DownloadColumn, Progress, TaskID, TextColumn

from app.cli._common import DEFAULT_URL as _URL
from app.cli._common import (
    EXIT_USAGE,
    JsonOpt,
    KeyOpt,
    UrlOpt,
    api,
    err,
    fail,
    fields,
    mm,
    print_json,
    read_file,
    table,
)

app = typer.Typer(help="campaigns: list, show", no_args_is_help=True)


@app.command("list")
def list_campaigns(
    robot: Annotated[int | None, typer.Option(help="only this robot's")] = None,
    url: UrlOpt = _URL,
    key: KeyOpt = None,
    json: JsonOpt = False,
) -> None:
    """Campaigns with their point counts."""
    with api(url, key) as c:
        rows = c.get("/api/v1/campaigns", params={} if robot is None else {"robot_id": robot})
    if json:
        return print_json(rows)
    table(
        "campaigns",
        ["id", "robot", "name", "region", "tool", "points"],
        [
            (
                r["id"],
                r["robot_id"],
                r["name"],
                r.get("region_id"),
                r["tool_source"],
                r["point_count"],
            )
            for r in rows
        ],
    )


@app.command()
def create(
    robot: Annotated[int, typer.Option(help="robot id")],
    name: Annotated[str, typer.Option(help="campaign name (unique per robot)")],
    notes: Annotated[str | None, typer.Option(help="free text")] = None,
    url: UrlOpt = _URL,
    key: KeyOpt = None,
    json: JsonOpt = False,
) -> None:
    """Create a campaign measured with the robot's default tool; prints its id."""
    body = {"robot_id": robot, "name": name, **({"notes": notes} if notes else {})}
    with api(url, key) as c:
        row = c.post("/api/v1/campaigns", json=body)
    if json:
        return print_json(row)
    print(f"campaign {row['id']}: {row['name']} (robot {robot})")


@app.command()
def show(
    campaign_id: Annotated[int, typer.Argument(help="campaign id")],
    url: UrlOpt = _URL,
    key: KeyOpt = None,
    json: JsonOpt = False,
) -> None:
    """A campaign with its |e| statistics (mm)."""
    with api(url, key) as c:
        row = c.get(f"/api/v1/campaigns/{campaign_id}")
    if json:
        return print_json(row)
    e = row.get("errors") or {}
    fields(
        f"campaign {row['id']}: {row['name']}",
        {
            "robot": row["robot_id"],
            "region": row.get("region_id"),
            "tool": row["tool_source"],
            "points": row["point_count"],
            "|e| mean / max / rms (mm)": f"{mm(e.get('mean_mm'))} / {mm(e.get('max_mm'))} / "
            f"{mm(e.get('rms_mm'))}",
        },
    )


ImportFormatOpt = Literal["auto", "csv", "ipa", "spatial-analyzer", "generic-csv"]


def _chunks(data: bytes, bar: Progress, task: TaskID, size: int = 1 << 16) -> Iterator[bytes]:
    for i in range(0, len(data), size):
        yield data[i : i + size]
        bar.update(task, advance=min(size, len(data) - i))


def import_file(
    file: Annotated[Path, typer.Argument(help="the tracker file")],
    campaign: Annotated[int, typer.Option("--campaign", help="campaign id to add the points to")],
    format: Annotated[
        ImportFormatOpt,
        typer.Option(
            help="csv: the service's own j1..j6,x,y,z[,label] (deg, mm); ipa, spatial-analyzer, "
            "generic-csv: tracker exports; auto: csv when the header starts with j1"
        ),
    ] = "auto",
    frame: Annotated[Literal["world", "base"], typer.Option(help="frame of the points")] = "world",
    url: UrlOpt = _URL,
    key: KeyOpt = None,
    json: JsonOpt = False,
) -> None:
    """Upload a file of measured points to a campaign (all or nothing), with a progress bar."""
    data = read_file(file)
    if format == "auto":
        head = data[:200].decode("utf-8", "replace").lstrip().lower()
        if not head.startswith("j1"):
            fail(
                f"{file}: not a j1..j6,x,y,z CSV; give --format "
                "(ipa, spatial-analyzer, generic-csv)",
                EXIT_USAGE,
            )
        format = "csv"
    params: dict[str, str]
    if format == "csv":
        path, params, ctype = (
            f"/api/v1/campaigns/{campaign}/measurements",
            {"frame": frame},
            "text/csv",
        )
    else:
        path, params, ctype = (
            f"/api/v1/campaigns/{campaign}/imports",
            {"format": format, "options": f'{{"frame": "{frame}"}}'},
            "application/octet-stream",
        )
    with api(url, key) as c, Progress(
        TextColumn(f"upload {file.name}"), BarColumn(), DownloadColumn(), console=err,
        disable=json,
    ) as bar:  # fmt: skip
        task = bar.add_task("upload", total=len(data))
        body = c.request(
            "POST",
            path,
            params=params,
            content=_chunks(data, bar, task),
            headers={"Content-Type": ctype, "Content-Length": str(len(data))},
        ).json()
    if json:
        return print_json(body)
    total = body.get("total", body.get("count"))
    print(f"imported {body['count']} points into campaign {campaign} ({total} in all)")
