"""A simulated SINUMERIK 840D sl for integrators and tests: an OPC UA server with the NC's
R-parameter node ids, and the NC side of the handshake as the shipped PCS_COMP.SPF runs it.

* :class:`NCSimulator` -- asyncua server modelling the NC's R parameters:
  ``ns=<i>;s=/Channel/Parameter/R[u1,<n>]`` in the namespace ``SinumerikVarProvider`` (its
  index is 2 unless ``namespaces_before`` registers others first, so a client that hard-codes
  ns=2 fails), range nodes ``R[u1,<first>,#<count>]`` (read-only, computed at read time),
  Double writes without timestamps only (others are refused, as on the NC). Optionally
  secured like a SINUMERIK server set to refuse the None policy (:class:`ServerSecurity`):
  Basic256Sha256 Sign/SignAndEncrypt only, a trust list (a client certificate must be in
  ``trusted/``; an unknown one is refused and copied to ``rejected/``, as the NC's OPC UA
  certificate store does), user/password, and write rights per user (what ``GiveUserAccess``
  grants on the NC).
* :class:`SimulatedNC` -- the PCS_COMP.SPF logic against that server's R parameters, with the
  shipped SPF's timing (:data:`ROUND_S`, :data:`ROUNDS`, :data:`WATCHDOG_WAIT_S`; a docs test
  checks they are the SPF's), a retentive epoch incremented at every program start, and the
  PROG_EVENT routine that clears the handshake on reset. :meth:`SimulatedNC.run_holes` is
  PCS_DEMO.MPF: it drills a hole only when PCS_COMP returned 0.
* :func:`run_sim_nc` -- ``robopcs sim nc``: serve the simulated NC and optionally run a
  marked program's holes through the handshake.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Awaitable, Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from app.pcs import rparams
from app.pcs.rparams import RBlockLayout

if TYPE_CHECKING:
    from asyncua import Server, ua

log = logging.getLogger("robopcs.sim.nc")

ROUND_S = 0.1
"""PCS_COMP.SPF waits ``G4 F0.1`` (100 ms) per round of its answer loop."""
ROUNDS = 100
"""PCS_COMP.SPF gives up after this many rounds: a timeout of ROUNDS x ROUND_S = 10 s (on the
NC each round also costs a STOPRE, so the real wait is at least that). Set from the bridge's
measured cold start (bench/pcs.py, docs/840d/README.md) with a margin of about 2x its worst
measured value; a bridge that is down before the request is caught by the watchdog check
instead, in WATCHDOG_WAIT_S."""
WATCHDOG_WAIT_S = 0.3
"""PCS_COMP.SPF reads the watchdog R[B+50], waits ``G4 F0.3`` (three bridge polls of 100 ms)
and requests only if the value changed."""


def double(value: float) -> ua.DataValue:
    """A Double DataValue without source/server timestamps (what the NC's server accepts)."""
    from asyncua import ua

    return ua.DataValue(ua.Variant(float(value), ua.VariantType.Double))


@dataclass(frozen=True)
class ClientWrite:
    """One value a client wrote (as the simulated NC received it)."""

    node_id: str
    value: Any
    variant_type: Any
    source_timestamp: Any
    server_timestamp: Any
    request: int
    """Index of the Write service call it came in (writes in one call share it)."""
    time: float = 0.0
    """time.monotonic() when it arrived."""


@dataclass(frozen=True)
class ServerSecurity:
    """A secured simulated NC: its own certificate and key, a trust-list directory holding
    ``trusted/`` and ``rejected/``, and the users (name -> password) with write rights for
    those in ``writers``."""

    certificate: Path
    private_key: Path
    pki_dir: Path
    users: Mapping[str, str]
    writers: frozenset[str] = frozenset()
    application_uri: str = "urn:robopcs:sim-nc"

    @property
    def trusted(self) -> Path:
        return self.pki_dir / "trusted"

    @property
    def rejected(self) -> Path:
        return self.pki_dir / "rejected"


class _TrustList:
    """Certificate validator: asyncua's basic checks (validity, application URI, key usage),
    then the client certificate must be one of the DER/PEM files in ``trusted/``; an unknown
    one is written to ``rejected/`` and refused (BadCertificateUntrusted)."""

    def __init__(self, security: ServerSecurity) -> None:
        from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions

        self.security = security
        self._basic = CertificateValidator(
            CertificateValidatorOptions.BASIC_VALIDATION | CertificateValidatorOptions.PEER_CLIENT
        )
        self.rejected_count = 0

    def _trusted_ders(self) -> set[bytes]:
        from cryptography import x509
        from cryptography.hazmat.primitives.serialization import Encoding

        out = set()
        for p in self.security.trusted.glob("*"):
            data = p.read_bytes()
            try:
                cert = (
                    x509.load_pem_x509_certificate(data)
                    if data.lstrip().startswith(b"-----")
                    else x509.load_der_x509_certificate(data)
                )
            except ValueError:
                continue
            out.add(cert.public_bytes(Encoding.DER))
        return out

    async def __call__(self, cert: Any, app_description: ua.ApplicationDescription) -> None:
        from asyncua import ua
        from asyncua.common.utils import ServiceError
        from cryptography.hazmat.primitives.serialization import Encoding

        await self._basic(cert, app_description)
        der = cert.public_bytes(Encoding.DER)
        if der not in self._trusted_ders():
            self.rejected_count += 1
            self.security.rejected.mkdir(parents=True, exist_ok=True)
            name = f"{cert.fingerprint(_sha1()).hex()}.der"
            (self.security.rejected / name).write_bytes(der)
            raise ServiceError(ua.StatusCodes.BadCertificateUntrusted)


def _sha1() -> Any:
    from cryptography.hazmat.primitives import hashes

    return hashes.SHA1()


class _Users:
    """User manager: name/password from :attr:`ServerSecurity.users`; anonymous refused."""

    def __init__(self, users: Mapping[str, str]) -> None:
        self.users = dict(users)

    def get_user(
        self, iserver: Any, username: Any = None, password: Any = None, certificate: Any = None
    ) -> Any:
        from asyncua.crypto.permission_rules import User, UserRole

        if username is None or self.users.get(username) != password:
            return None
        return User(role=UserRole.User, name=username)


class _WriteRights:
    """Permission ruleset: every user may read; only ``writers`` may write (GiveUserAccess)."""

    def __init__(self, writers: frozenset[str]) -> None:
        from asyncua import ua
        from asyncua.crypto.permission_rules import SimpleRoleRuleset

        self._base = SimpleRoleRuleset()
        self.writers = writers
        self._write = ua.NodeId(ua.Int32(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary))

    def check_validity(self, user: Any, action_type_id: Any, body: Any) -> bool:
        if action_type_id == self._write and getattr(user, "name", None) not in self.writers:
            return False
        return bool(self._base.check_validity(user, action_type_id, body))


class NCSimulator:
    """asyncua server modelling the NC's R parameters ``r_numbers`` (Double, writable) and
    their range nodes from ``min(r_numbers)`` on. Writes with a timestamp or another type
    than Double are refused, as on the NC; every accepted client write is logged in
    :attr:`writes`. The NC side reads and writes its R parameters locally (:meth:`get`,
    :meth:`set`), like a part program. ``host`` ``127.0.0.1`` by default (``0.0.0.0`` to
    serve a cell's network)."""

    def __init__(
        self,
        *,
        port: int | None = None,
        host: str = "127.0.0.1",
        r_numbers: Iterable[int] = range(100, 100 + rparams.DEFAULT_LENGTH),
        index_offset: int = 0,
        channel: int = 1,
        namespaces_before: int = 0,
        security: ServerSecurity | None = None,
    ) -> None:
        if not port:
            # imported here: only the simulator needs a free port, and app.devserver brings
            # httpx and subprocess handling that the bridge itself never uses
            from app.devserver import free_port

            port = free_port()
        self.port = port
        self.host = host
        self.endpoint = f"opc.tcp://{'127.0.0.1' if host == '0.0.0.0' else host}:{self.port}"
        self.r_numbers = list(r_numbers)
        self.index_offset = index_offset
        self.channel = channel
        self.namespaces_before = namespaces_before
        self.security = security
        self.ns = 2
        self.writes: list[ClientWrite] = []
        self.refused_writes = 0
        self.trust_list: _TrustList | None = None
        self._write_calls = 0
        self.server: Server | None = None

    def node_id_string(self, n: int) -> str:
        return rparams.opcua_r_node_id(
            n, channel=self.channel, index_offset=self.index_offset, ns=self.ns
        )

    def node_id(self, n: int) -> ua.NodeId:
        from asyncua import ua

        return ua.NodeId.from_string(self.node_id_string(n))

    async def start(self) -> None:
        from asyncua import Server, ua

        sec = self.security
        server = Server(user_manager=None if sec is None else _Users(sec.users))  # type: ignore[arg-type]
        await server.init()
        server.set_endpoint(f"opc.tcp://{self.host}:{self.port}/")
        if sec is None:
            server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        else:
            await server.set_application_uri(sec.application_uri)
            server.set_security_policy(
                [
                    ua.SecurityPolicyType.Basic256Sha256_Sign,
                    ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt,
                ],
                permission_ruleset=_WriteRights(sec.writers),  # type: ignore[arg-type]
            )
            server.set_identity_tokens([ua.UserNameIdentityToken])
            await server.load_certificate(str(sec.certificate))
            await server.load_private_key(str(sec.private_key))
            sec.trusted.mkdir(parents=True, exist_ok=True)
            self.trust_list = _TrustList(sec)
            server.set_certificate_validator(self.trust_list)
        for i in range(self.namespaces_before):
            await server.register_namespace(f"urn:robopcs:sim-nc:other-{i}")
        self.ns = await server.register_namespace(rparams.SINUMERIK_NAMESPACE_URI)
        objects = server.nodes.objects
        for n in self.r_numbers:
            nid = self.node_id(n)
            var = await objects.add_variable(nid, str(nid.Identifier), 0.0, ua.VariantType.Double)
            await var.set_writable()
        first = min(self.r_numbers)
        for count in range(1, len(self.r_numbers) + 1):
            rid = rparams.opcua_r_range_node_id(
                first, count, channel=self.channel, index_offset=self.index_offset, ns=self.ns
            )
            nid = ua.NodeId.from_string(rid)
            await objects.add_variable(
                nid, str(nid.Identifier), [0.0] * count, ua.VariantType.Double
            )
            server.iserver.aspace.set_attribute_value_callback(
                nid, ua.AttributeIds.Value, self._range_reader(first, count)
            )
        from asyncua.common.callback import CallbackType

        server.subscribe_server_callback(CallbackType.PreWrite, self._on_write)
        self.server = server
        await server.start()

    def _range_reader(self, first: int, count: int) -> Callable[..., ua.DataValue]:
        from asyncua import ua

        def read(_nodeid: ua.NodeId, _attr: ua.AttributeIds) -> ua.DataValue:
            vals = [self.get(n) for n in range(first, first + count)]
            return ua.DataValue(ua.Variant(vals, ua.VariantType.Double))

        return read

    def _on_write(self, event: Any, _dispatcher: Any) -> None:
        from asyncua import ua

        if not event.is_external:
            return  # the server's own bookkeeping and the NC side's local writes
        self._write_calls += 1
        for wv in event.request_params.NodesToWrite:
            if wv.NodeId.NamespaceIndex != self.ns:
                continue
            dv = wv.Value
            ok = (
                dv.SourceTimestamp is None
                and dv.ServerTimestamp is None
                and dv.Value is not None
                and dv.Value.VariantType == ua.VariantType.Double
            )
            if not ok:
                # the NC refuses it; here the value is replaced by the old one before the write
                self.refused_writes += 1
                assert self.server is not None  # start() registered this callback
                old = self.server.iserver.aspace.read_attribute_value(
                    wv.NodeId, ua.AttributeIds.Value
                )
                wv.Value = old
                continue
            self.writes.append(
                ClientWrite(
                    wv.NodeId.to_string(),
                    dv.Value.Value,
                    dv.Value.VariantType,
                    dv.SourceTimestamp,
                    dv.ServerTimestamp,
                    self._write_calls,
                    time.monotonic(),
                )
            )

    def get(self, n: int) -> float:
        from asyncua import ua

        assert self.server is not None
        dv = self.server.iserver.aspace.read_attribute_value(self.node_id(n), ua.AttributeIds.Value)
        assert dv.Value is not None  # every R parameter node holds a Double
        return float(dv.Value.Value)

    async def set(self, n: int, value: float) -> None:
        assert self.server is not None
        await self.server.write_attribute_value(self.node_id(n), double(value))

    async def set_many(self, values: Mapping[int, float]) -> None:
        for n, v in values.items():
            await self.set(n, v)

    async def stop(self) -> None:
        if self.server is not None:
            await self.server.stop()
            self.server = None


# -- the NC side: PCS_COMP.SPF, PROG_EVENT, PCS_DEMO.MPF ---------------------------------------


@dataclass(frozen=True)
class PcsCompResult:
    """What PCS_COMP returned: ``status`` 0 (moved to ``pose``), a robopcs code (-1..-99) or
    an :data:`app.pcs.rparams.NC_STATUS` value (-100 timeout, -101 stale, -102 not alive);
    ``block`` the R values the NC read at the end (B+0..B+50)."""

    status: int
    pose: list[float] | None
    epoch: int
    seq: int
    waited_s: float
    block: dict[int, float] = field(default_factory=dict)


class SimulatedNC:
    """The NC channel's part of the handshake, on :class:`NCSimulator`'s R parameters.

    ``epoch`` is the retentive counter (a GUD on the NC): :meth:`program_start` increments it
    (PROG_EVENT at part-program start), :meth:`reset` clears R[B+0] (PROG_EVENT at reset and
    abort) and cancels the running PCS_COMP. ``before_request`` (tests): awaited after the
    watchdog check and before the request is written.
    """

    def __init__(
        self,
        sim: NCSimulator,
        layout: RBlockLayout = rparams.DEFAULT_LAYOUT,
        *,
        epoch: int = 0,
        check_watchdog: bool = True,
        rounds: int = ROUNDS,
        round_s: float = ROUND_S,
        watchdog_wait_s: float = WATCHDOG_WAIT_S,
        before_request: Callable[[], Awaitable[None]] | None = None,
    ) -> None:
        self.sim = sim
        self.layout = layout
        self.epoch = epoch
        self.check_watchdog = check_watchdog
        self.rounds = rounds
        self.round_s = round_s
        self.watchdog_wait_s = watchdog_wait_s
        self.before_request = before_request
        self.moves: list[tuple[int, list[float]]] = []
        """(point id, frame) of every G1 to a compensated frame, in order."""
        self.drilled: list[int] = []

    async def program_start(self) -> None:
        """PROG_EVENT at program start: epoch + 1; PCS_DEMO's first blocks: R[B+0] = 0 and the
        sequence counter restarts (R[B+1] = 0)."""
        self.epoch += 1
        await self.sim.set(self.layout.handshake, 0.0)
        await self.sim.set(self.layout.sequence, 0.0)

    async def reset(self) -> None:
        """PROG_EVENT at reset/abort: R[B+0] = 0 (no request is left pending)."""
        await self.sim.set(self.layout.handshake, 0.0)

    def _block(self) -> dict[int, float]:
        lay = self.layout
        return {n: self.sim.get(n) for n in range(lay.base, lay.watchdog + 1)}

    async def pcs_comp(
        self,
        point_id: int,
        pose_nc: Sequence[float],
        *,
        status: int | None = None,
        turn: int | None = None,
        axes_deg: Sequence[float] | None = None,
        d_number: int | None = None,
        frame_nc: Sequence[float] | None = None,
        part_serial: int | None = None,
    ) -> PcsCompResult:
        """One PCS_COMP call, as the shipped SPF runs it. The shipped SPF sends the axis
        values ``$AA_IM`` of the position reached; this simulator has no robot, so
        ``axes_deg`` (and STAT/TU, D number, frame) are sent only when the caller gives them."""
        lay, sim = self.layout, self.sim
        if self.check_watchdog:
            w0 = sim.get(lay.watchdog)
            await asyncio.sleep(self.watchdog_wait_s)  # G4 F0.3, STOPRE
            if sim.get(lay.watchdog) == w0:
                return PcsCompResult(
                    rparams.NC_STATUS["not_alive"], None, self.epoch, -1, 0.0, self._block()
                )
        if self.before_request is not None:
            await self.before_request()
        seq = int(sim.get(lay.sequence)) + 1
        if seq > rparams.SEQ_MAX:
            seq = 1
        req = rparams.request_block(
            lay,
            seq=seq,
            epoch=self.epoch,
            point_id=point_id,
            pose_nc=pose_nc,
            status=status,
            turn=turn,
            axes_deg=axes_deg,
            d_number=d_number,
            frame_nc=frame_nc,
            part_serial=part_serial,
        )
        hs = req.pop(lay.handshake)
        await sim.set_many(req)  # the values first
        await sim.set(lay.handshake, hs)  # R[B+0] = 1 last, then STOPRE
        t_req = time.monotonic()
        for _ in range(self.rounds):
            await asyncio.sleep(self.round_s)  # G4 F0.1, STOPRE
            h = sim.get(lay.handshake)
            if h == rparams.HS_RESULT or h < 0:
                break
        else:
            await sim.set(lay.handshake, 0.0)
            return PcsCompResult(
                rparams.NC_STATUS["timeout"], None, self.epoch, seq, time.monotonic() - t_req
            )
        waited = time.monotonic() - t_req
        block = self._block()
        if block[lay.echo_epoch] != self.epoch or block[lay.echo_sequence] != seq:
            await sim.set(lay.handshake, 0.0)
            stale = rparams.NC_STATUS["stale_answer"]
            return PcsCompResult(stale, None, self.epoch, seq, waited, block)
        if h < 0:
            await sim.set(lay.handshake, 0.0)
            return PcsCompResult(int(h), None, self.epoch, seq, waited, block)
        pose = [block[n] for n in lay.compensated]
        self.moves.append((point_id, pose))  # G1 X=R109 Y=R110 ...
        await sim.set(lay.handshake, 0.0)
        return PcsCompResult(rparams.NC_STATUS["ok"], pose, self.epoch, seq, waited, block)

    async def run_holes(
        self, holes: Iterable[tuple[int, Sequence[float]]], **kwargs: Any
    ) -> list[PcsCompResult]:
        """PCS_DEMO.MPF: program start, then per hole PCS_COMP and the drilling cycle only on
        status 0; the program stops (M0) at the first non-zero status."""
        await self.program_start()
        out = []
        for pid, pose in holes:
            res = await self.pcs_comp(pid, pose, **kwargs)
            out.append(res)
            if res.status != 0:
                break  # PCS_DEMO: no DRILL_CYC, alarm and M0
            self.drilled.append(pid)
        return out


# -- robopcs sim nc ----------------------------------------------------------------------------


def run_sim_nc(
    *,
    host: str,
    port: int,
    layout: RBlockLayout,
    program: Path | None,
    convention: Any = None,
    base_T_wcs: Any = None,
    wait_alive_s: float = 60.0,
    out: Callable[[str], None] = print,
) -> int:
    """``robopcs sim nc``: serve the simulated NC until interrupted; with ``program`` (a
    marked MPF), wait for the bridge's watchdog, then run its marked holes through
    PCS_COMP as PCS_DEMO does and print one line per hole."""
    import signal

    async def main() -> int:
        sim = NCSimulator(
            port=port, host=host, r_numbers=range(layout.base, layout.base + layout.length)
        )
        await sim.start()
        out(f"simulated 840D sl: {sim.endpoint}, R{layout.base}..R{layout.last}")
        out(f"  R[B+0] node: {sim.node_id_string(layout.handshake)}")
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError):
                loop.add_signal_handler(sig, stop.set)
        rc = 0
        try:
            if program is not None:
                rc = await _run_program(
                    sim, layout, program, convention, base_T_wcs, wait_alive_s, out
                )
                if rc != 0:
                    return rc
            out("serving; Ctrl-C stops")
            await stop.wait()
        finally:
            await sim.stop()
        return rc

    return asyncio.run(main())


async def _run_program(
    sim: NCSimulator,
    layout: RBlockLayout,
    program: Path,
    convention: Any,
    base_T_wcs: Any,
    wait_alive_s: float,
    out: Callable[[str], None],
) -> int:
    from app.pcs.angles import DEFAULT_CONVENTION
    from app.pcs.nc import marked_points, parse_program

    points = [
        (mp.point_id, [float(v) for v in mp.pose_nc])
        for mp in marked_points(
            parse_program(program.read_text()), convention or DEFAULT_CONVENTION, base_T_wcs
        )
        if mp.pose_nc is not None and mp.point_id is not None
    ]
    out(f"{program.name}: {len(points)} marked holes; waiting for the bridge's watchdog")
    deadline = time.monotonic() + wait_alive_s
    w0 = sim.get(layout.watchdog)
    while sim.get(layout.watchdog) == w0:
        if time.monotonic() > deadline:
            out(f"no bridge within {wait_alive_s:g} s (R{layout.watchdog} unchanged)")
            return 1
        await asyncio.sleep(0.1)
    nc = SimulatedNC(sim, layout)
    results = await nc.run_holes(points)
    names = {
        v: k
        for table in (rparams.NC_STATUS, rparams.PROTOCOL_HANDSHAKE, rparams.REFUSAL_HANDSHAKE)
        for k, v in table.items()
    }
    for (pid, _), res in zip(points, results, strict=False):
        what = names.get(res.status, str(res.status))
        pose = "" if res.pose is None else " ".join(f"{v:.3f}" for v in res.pose)
        out(f"hole {pid}: {what} ({res.status}) after {res.waited_s * 1000:.0f} ms {pose}")
    drilled = len(nc.drilled)
    out(f"drilled {drilled} of {len(points)} holes")
    return 0 if drilled == len(points) else 1


def cli_main(
    *,
    host: str = "127.0.0.1",
    port: int = 4840,
    base: int = 100,
    length: int = rparams.DEFAULT_LENGTH,
    program: Path | None = None,
    wait_alive_s: float = 60.0,
) -> int:
    """``robopcs sim nc``; returns the exit code (1: a hole was not drilled, 2: bad options)."""
    import sys

    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(message)s")
    try:
        layout = RBlockLayout(base=base, length=length)
    except ValueError as exc:
        print(f"robopcs sim nc: {exc}", file=sys.stderr)
        return 2
    return run_sim_nc(
        host=host,
        port=port,
        layout=layout,
        program=program,
        wait_alive_s=wait_alive_s,
        out=lambda line: print(line, flush=True),
    )
