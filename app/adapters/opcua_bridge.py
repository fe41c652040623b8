"""OPC UA bridge: robopcs answers the NC's R-parameter handshake directly on the 840D sl.

The NC option "Access MyMachine / OPC UA" (default port 4840) exposes the channel's R
parameters as ``ns=<i>;s=/Channel/Parameter/R[u1,<n>]`` and range reads as
``ns=<i>;s=/Channel/Parameter/R[u1,<first>,#<count>]`` (node ids are case-sensitive), ``i``
being the index of the namespace ``SinumerikVarProvider`` (resolved from its URI at every
connect, never assumed); values must be written as Double without timestamps; the server
allows 10 sessions (the bridge uses one) and a 100 ms minimum sampling interval.

Security (:class:`SecurityConfig`): Basic256Sha256 with Sign or SignAndEncrypt, a client
certificate and key whose URI SubjectAltName is the client's application URI
(:func:`make_certificate` writes a self-signed pair), plus user and password. The NC must
trust the certificate (its trust list) and the user needs write rights (``GiveUserAccess``):
docs/840d/README.md.

Loop (one session, :class:`Bridge`), polling, not subscribing: every ``poll_ms`` (>= 100 ms)
read the request part B+0..B+35 in one range read (or 36 single nodes); when R[B+0] is 1
(request) compute the answer (:class:`ServiceCompute`: the same compensation engine
as the HMI route, audited), then

1. re-read the request part: if any value the NC writes differs from what was computed for,
   drop the answer (counted in :attr:`BridgeStats.dropped_before_write`);
2. write the answer's values except R[B+0] in one Write call;
3. re-read the request part again: if it differs, drop (``dropped_before_handshake``) -- the
   values written in 2 carry the old request's epoch and sequence, which the NC rejects;
4. write R[B+0] alone, last.

The one window left, the NC moving on between 3 and 4 (one round trip), is closed on the NC
side: PCS_COMP.SPF accepts an answer only when R[B+36]/R[B+37] echo its own epoch and
sequence. A separate task increments the watchdog R[B+50] every poll cycle while the session
is up, so that the NC can check "PCS alive" before it requests. A lost connection is retried
with exponential backoff; a request stays pending (R[B+0] = 1) until answered or timed out.

The module imports asyncua and the pure codec only; :class:`ServiceCompute` imports the
database and service layers in a background thread started at construction (the process's
cold start: the connection to the NC and the service imports overlap).
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from app.pcs import rparams
from app.pcs.rparams import RBlockLayout

log = logging.getLogger("robopcs.bridge")

MIN_POLL_MS = 100.0
"""The NC's OPC UA server: 100 ms minimum sampling interval; the bridge polls no faster."""

DEFAULT_APPLICATION_URI = "urn:robopcs:opcua-bridge"
"""The bridge's OPC UA application URI (the certificate's URI SubjectAltName must match)."""

Compute = Callable[[Mapping[int, float | None]], Mapping[int, float]]
"""Block read from the NC (R number -> value, None if unreadable) -> R values to write."""


def double(value: float) -> Any:
    """A Double DataValue without source/server timestamps (what the NC's server accepts)."""
    from asyncua import ua

    return ua.DataValue(ua.Variant(float(value), ua.VariantType.Double))


@dataclass(frozen=True)
class SecurityConfig:
    """OPC UA channel security. ``policy`` ``"None"`` (no certificate; user/password still
    possible) or ``"Basic256Sha256"`` with ``mode`` ``"Sign"`` or ``"SignAndEncrypt"``, the
    client ``certificate`` (DER or PEM) and ``private_key`` (PEM), optionally the server's
    certificate (else taken from the server's endpoint list)."""

    policy: Literal["None", "Basic256Sha256"] = "None"
    mode: Literal["Sign", "SignAndEncrypt"] = "SignAndEncrypt"
    certificate: Path | None = None
    private_key: Path | None = None
    private_key_password: str | None = None
    server_certificate: Path | None = None
    application_uri: str = DEFAULT_APPLICATION_URI

    def __post_init__(self) -> None:
        if self.policy not in ("None", "Basic256Sha256"):
            raise ValueError("security policy is None or Basic256Sha256")
        if self.mode not in ("Sign", "SignAndEncrypt"):
            raise ValueError("security mode is Sign or SignAndEncrypt")
        if self.policy != "None" and (self.certificate is None or self.private_key is None):
            raise ValueError(
                "Basic256Sha256 needs a client certificate and private key "
                "(robopcs bridge opcua --make-certificate writes a pair)"
            )


@dataclass(frozen=True)
class BridgeConfig:
    """Where and how to talk to the NC. ``index_offset``: added to an R number to get the
    OPC UA index (0 if ``R[u1,10]`` is R10, as documented; verify on the machine)."""

    endpoint: str
    layout: RBlockLayout = field(default_factory=RBlockLayout)
    channel: int = 1
    index_offset: int = 0
    poll_ms: float = MIN_POLL_MS
    user: str | None = None
    password: str | None = None
    read_mode: str = "range"  # "range": one R[u1,B,#36] read; "nodes": 36 R[u1,n] reads
    timeout_s: float = 4.0
    backoff_min_s: float = 0.5
    backoff_max_s: float = 10.0
    security: SecurityConfig = field(default_factory=SecurityConfig)
    namespace_uri: str = rparams.SINUMERIK_NAMESPACE_URI
    watchdog: bool = True

    def __post_init__(self) -> None:
        if self.poll_ms < MIN_POLL_MS:
            raise ValueError(f"poll_ms must be >= {MIN_POLL_MS:g} (the NC's sampling minimum)")
        if self.read_mode not in ("range", "nodes"):
            raise ValueError("read_mode is 'range' or 'nodes'")
        if self.backoff_min_s <= 0 or self.backoff_max_s < self.backoff_min_s:
            raise ValueError("0 < backoff_min_s <= backoff_max_s")

    def node_id(self, n: int, ns: int) -> str:
        return rparams.opcua_r_node_id(
            n, channel=self.channel, index_offset=self.index_offset, ns=ns
        )

    def range_node_id(self, first: int, count: int, ns: int) -> str:
        return rparams.opcua_r_range_node_id(
            first, count, channel=self.channel, index_offset=self.index_offset, ns=ns
        )


@dataclass
class BridgeStats:
    answered: int = 0
    refused: int = 0
    dropped_before_write: int = 0
    dropped_before_handshake: int = 0
    connects: int = 0
    connection_errors: int = 0
    watchdog_writes: int = 0
    answers: list[tuple[int, int, float]] = field(default_factory=list)
    """(epoch, sequence, handshake written) per answer, in order."""
    first_answer_at: float | None = None
    """time.monotonic() of the first answer written (cold-start measurement)."""

    @property
    def dropped_stale(self) -> int:
        return self.dropped_before_write + self.dropped_before_handshake


class Bridge:
    """One NC, one OPC UA session, one request at a time (the handshake is sequential)."""

    def __init__(
        self,
        config: BridgeConfig,
        compute: Compute,
        *,
        layout_from: Callable[[], RBlockLayout] | None = None,
    ) -> None:
        """``layout_from`` (blocking; run in a thread after each connect): the block layout
        when it is known only later (the robot's stored setting), replacing
        ``config.layout``; so connecting overlaps the service start."""
        self.config = config
        self.compute = compute
        self.layout_from = layout_from
        self.stats = BridgeStats()
        self.ns: int | None = None
        self._stop = asyncio.Event()
        self.connected = asyncio.Event()
        self._watchdog_value = 0

    def stop(self) -> None:
        self._stop.set()

    async def run(self) -> None:
        """Until :meth:`stop`: connect, serve, and on any connection failure wait
        (0.5 s, doubling up to 10 s by default) and reconnect."""
        backoff = self.config.backoff_min_s
        while not self._stop.is_set():
            try:
                await self._session()
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # connection lost / refused / timed out: retry
                self.connected.clear()
                self.stats.connection_errors += 1
                log.warning(
                    "bridge: %s: %s; reconnecting in %.1f s",
                    self.config.endpoint,
                    _describe(exc),
                    backoff,
                )
                if await self._sleep(backoff):
                    return
                backoff = min(2.0 * backoff, self.config.backoff_max_s)
                continue
            backoff = self.config.backoff_min_s

    async def _sleep(self, seconds: float) -> bool:
        """Sleep unless stopped; True if stopped."""
        try:
            await asyncio.wait_for(self._stop.wait(), timeout=seconds)
        except TimeoutError:
            return False
        return True

    async def _client(self) -> Any:
        from asyncua import Client, ua
        from asyncua.crypto import security_policies

        cfg, sec = self.config, self.config.security
        client = Client(cfg.endpoint, timeout=cfg.timeout_s)
        client.application_uri = sec.application_uri
        if sec.policy != "None":
            server_cert = None if sec.server_certificate is None else str(sec.server_certificate)
            await client.set_security(
                security_policies.SecurityPolicyBasic256Sha256,
                certificate=str(sec.certificate),
                private_key=str(sec.private_key),
                private_key_password=sec.private_key_password,
                server_certificate=server_cert,
                mode=getattr(ua.MessageSecurityMode, sec.mode),
            )
        if cfg.user is not None:
            client.set_user(cfg.user)
            client.set_password(cfg.password or "")
        return client

    async def _session(self) -> None:
        cfg = self.config
        client = await self._client()
        async with client:
            try:
                self.ns = await client.get_namespace_index(cfg.namespace_uri)
            except ValueError:
                raise ConnectionError(
                    f"the server has no namespace {cfg.namespace_uri!r} (not a SINUMERIK "
                    "OPC UA server, or another --namespace-uri)"
                ) from None
            if self.layout_from is not None:
                lay = await asyncio.to_thread(self.layout_from)
                if lay != cfg.layout:
                    self.config = cfg = dataclasses.replace(cfg, layout=lay)
            self.stats.connects += 1
            self.connected.set()
            log.info("bridge: connected to %s (namespace index %d)", cfg.endpoint, self.ns)
            watchdog = asyncio.create_task(self._watchdog(client)) if cfg.watchdog else None
            try:
                while not self._stop.is_set():
                    await self.step(client)
                    if watchdog is not None and watchdog.done():
                        watchdog.result()  # a failed watchdog write: reconnect
                    if await self._sleep(cfg.poll_ms / 1000.0):
                        break
            finally:
                if watchdog is not None:
                    watchdog.cancel()
                    await asyncio.gather(watchdog, return_exceptions=True)
        self.connected.clear()

    async def _watchdog(self, client: Any) -> None:
        """R[B+50] += 1 every poll cycle (1..999999, wrapping) while the session is up."""
        assert self.ns is not None
        node = client.get_node(self.config.node_id(self.config.layout.watchdog, self.ns))
        while True:
            self._watchdog_value = self._watchdog_value % rparams.SEQ_MAX + 1
            await node.write_value(double(self._watchdog_value))
            self.stats.watchdog_writes += 1
            await asyncio.sleep(self.config.poll_ms / 1000.0)

    async def _read(self, client: Any, first: int, count: int) -> dict[int, Any]:
        cfg = self.config
        assert self.ns is not None
        if cfg.read_mode == "range" and count > 1:
            vals = await client.get_node(cfg.range_node_id(first, count, self.ns)).read_value()
            vals = list(vals) if isinstance(vals, list | tuple) else [vals]
        else:
            nodes = [client.get_node(cfg.node_id(n, self.ns)) for n in range(first, first + count)]
            vals = await client.read_values(nodes)
        return {first + i: v for i, v in enumerate(vals[:count])}

    async def read_request(self, client: Any) -> dict[int, Any]:
        """The request part B+0..B+35 as the NC holds it now."""
        part = self.config.layout.request_part
        return await self._read(client, part.start, len(part))

    async def write_body(self, client: Any, body: list[tuple[int, float]]) -> None:
        """Every answer value except R[B+0], in one Write call."""
        assert self.ns is not None
        if body:
            await client.write_values(
                [client.get_node(self.config.node_id(n, self.ns)) for n, _ in body],
                [double(v) for _, v in body],
            )

    async def write_handshake(self, client: Any, value: float) -> None:
        assert self.ns is not None
        node = client.get_node(self.config.node_id(self.config.layout.handshake, self.ns))
        await node.write_value(double(value))

    async def step(self, client: Any) -> str:
        """One poll: ``idle`` (no request), ``answered`` or ``dropped`` (the NC moved on)."""
        lay = self.config.layout
        # one read per poll: the whole request part (R[B+0] with it), not R[B+0] and then
        # the rest, which costs a round trip more per request
        blk = await self.read_request(client)
        if blk.get(lay.handshake) != rparams.HS_REQUEST:
            return "idle"
        asked = rparams.request_values(lay, blk)
        try:
            values = dict(await asyncio.to_thread(self.compute, blk))
        except Exception:  # compute must not raise; answer -99 rather than leave the NC waiting
            log.exception("bridge: compute failed")
            epoch, seq = rparams.request_id_of(lay, blk)
            values = rparams.encode_refusal(lay, None, "internal_error", seq=seq, epoch=epoch)
        if rparams.request_values(lay, await self.read_request(client)) != asked:
            self.stats.dropped_before_write += 1
            self._log_drop(blk, "before writing")
            return "dropped"
        order = rparams.write_order(lay, values)
        await self.write_body(client, [(n, v) for n, v in order if n != lay.handshake])
        if rparams.request_values(lay, await self.read_request(client)) != asked:
            self.stats.dropped_before_handshake += 1
            self._log_drop(blk, "before setting the handshake")
            return "dropped"
        hs = float(values[lay.handshake])
        await self.write_handshake(client, hs)  # last: the NC sees 3 only after the result
        self.stats.answered += 1
        if self.stats.first_answer_at is None:
            self.stats.first_answer_at = time.monotonic()
        if hs < 0:
            self.stats.refused += 1
        self.stats.answers.append(
            (
                int(values.get(lay.echo_epoch, -1)),
                int(values.get(lay.echo_sequence, -1)),
                hs,
            )
        )
        return "answered"

    def _log_drop(self, blk: Mapping[int, Any], when: str) -> None:
        lay = self.config.layout
        log.warning(
            "bridge: request epoch %s seq %s point %s changed on the NC %s: answer dropped",
            blk.get(lay.epoch),
            blk.get(lay.sequence),
            blk.get(lay.point_id),
            when,
        )


def _describe(exc: BaseException) -> str:
    """A connection failure in words, with the NC-side fix where one is known."""
    text = f"{type(exc).__name__}: {exc}"
    name = type(exc).__name__
    if "BadCertificateUntrusted" in name or "BadSecurityChecksFailed" in name:
        return text + " (trust the bridge's certificate on the NC: docs/840d/README.md)"
    if "BadUserAccessDenied" in name or "BadIdentityToken" in name:
        return text + " (user/password, or write rights: GiveUserAccess on the NC)"
    return text


# -- the service side --------------------------------------------------------------------------
class ServiceCompute:
    """The bridge's compute: the compensation engine's ``exchange`` (the same path as the HMI
    route: :mod:`app.services.engine`) on its own database connection
    (``settings.sqlalchemy_url``), with its own engine and audit spool (flushed on
    :meth:`close`). ``layout`` None: the robot's stored layout.

    Construction returns at once: a background thread imports the service layers, checks the
    robot and prepares its active model while the caller connects to the NC (the first
    exchange loads the compiled kernels it needs from numba's cache, which ``robopcs
    precompile`` fills). :meth:`wait_ready` re-raises
    what that thread failed with (an unknown robot: a ProblemError); a block computed before
    the thread is done waits for it.
    """

    def __init__(
        self,
        robot_id: int,
        *,
        settings: Any | None = None,
        layout: RBlockLayout | None = None,
        api_key_name: str = "opcua-bridge",
    ) -> None:
        self.robot_id = robot_id
        self.api_key_name = api_key_name
        self._settings = settings
        self._layout_override = layout
        self.layout: RBlockLayout = layout or rparams.DEFAULT_LAYOUT
        self._ready = threading.Event()
        self._layout_known = threading.Event()
        self._error: BaseException | None = None
        self._lock = threading.Lock()
        self._closed = False
        self.timings: dict[str, float] = {}
        self._thread = threading.Thread(target=self._start, name="robopcs-bridge-init", daemon=True)
        self._thread.start()

    def _start(self) -> None:
        t0 = time.perf_counter()
        try:
            from app.config import get_settings
            from app.db.session import make_engine, make_sessionmaker
            from app.services import pcs as pcs_service
            from app.services.audit import AuditSpool
            from app.services.engine import CompensationEngine

            self.timings["imports_s"] = time.perf_counter() - t0
            self._pcs = pcs_service
            self.settings = self._settings or get_settings()
            self._engine = make_engine(self.settings.sqlalchemy_url)
            self._sessions = make_sessionmaker(self._engine)
            self.audit = AuditSpool.from_settings(self._sessions, self.settings)
            self._compensation = CompensationEngine(self._sessions, self.audit)
            self._compensation.kernels_warm = True  # the bridge's own thread: no event loop
            with self._sessions() as db:  # an unknown robot is a configuration error
                st = self._compensation.settings(db, self.robot_id)
                self.layout = self._layout_override or st.layout
                self._layout_known.set()
                try:  # the first answer should not pay for the model load
                    self._compensation.prepare(db, self.robot_id, None)
                except Exception as exc:  # no active model yet: answered with its code later
                    log.info("bridge: no preparation at start: %s", exc)
            self.audit.start()
            # No warm_up_kernels() here: the first exchange loads the compiled kernels its
            # model uses from numba's cache (robopcs precompile), fewer than all of them.
            self.timings["ready_s"] = time.perf_counter() - t0
        except BaseException as exc:
            self._error = exc
        finally:
            self._layout_known.set()
            self._ready.set()

    def wait_layout(self) -> RBlockLayout:
        """The block layout, once the robot's settings are read (re-raises a failed start)."""
        self._layout_known.wait()
        if self._error is not None:
            raise self._error
        return self.layout

    def wait_ready(self, timeout_s: float | None = None) -> None:
        """Block until the background start is done; re-raise its failure."""
        if not self._ready.wait(timeout_s):
            raise TimeoutError("the bridge's service start did not finish")
        if self._error is not None:
            raise self._error

    def __call__(self, block: Mapping[int, float | None]) -> dict[int, float]:
        try:
            self.wait_ready()
        except Exception as exc:
            log.error("bridge: service start failed: %s", exc)
            epoch, seq = rparams.request_id_of(self.layout, dict(block))
            return rparams.encode_refusal(self.layout, None, "internal_error", seq=seq, epoch=epoch)
        with self._lock:
            try:
                res = self._compensation.exchange(
                    self.robot_id,
                    dict(block),
                    who=self.api_key_name,
                    source="opcua",
                    layout=self.layout,
                )
                return dict(res.values)
            except Exception as exc:  # database down, robot deleted...: -99, reason logged
                log.exception("bridge: exchange failed")
                epoch, seq = rparams.request_id_of(self.layout, dict(block))
                self.audit.record(
                    robot_id=self.robot_id,
                    model_id=None,
                    api_key_name=self.api_key_name,
                    route=self._pcs.AUDIT_EXCHANGE,
                    outcome="error",
                    code="internal_error",
                    request=self._pcs.json_safe({"source": "opcua", "r": dict(block)}),
                    response={"detail": f"{type(exc).__name__}: {exc}"[:500]},
                )
                return rparams.encode_refusal(
                    self.layout, None, "internal_error", seq=seq, epoch=epoch
                )

    def close(self) -> None:
        self._ready.wait()
        if self._error is None and not self._closed:
            self._closed = True
            self.audit.stop()
            self._engine.dispose()


# -- certificates ----------------------------------------------------------------------------------
def make_certificate(
    cert_file: Path,
    key_file: Path,
    *,
    application_uri: str = DEFAULT_APPLICATION_URI,
    host_name: str | None = None,
    days: int = 365 * 5,
) -> tuple[Path, Path]:
    """Write a self-signed OPC UA client certificate (DER) and its RSA-2048 private key (PEM,
    unencrypted: keep it readable by the bridge's user only) whose URI SubjectAltName is
    ``application_uri``; ``host_name`` (default: this machine's) goes in as a DNS name.
    Existing files are overwritten."""
    import socket

    from asyncua.crypto import cert_gen
    from cryptography import x509
    from cryptography.hazmat.primitives.serialization import Encoding
    from cryptography.x509.oid import ExtendedKeyUsageOID

    host = host_name or socket.gethostname()
    key = cert_gen.generate_private_key()
    cert = cert_gen.generate_self_signed_app_certificate(
        key,
        "robopcs OPC UA bridge",
        {"organizationName": "robopcs"},
        [x509.UniformResourceIdentifier(application_uri), x509.DNSName(host)],
        extended=[ExtendedKeyUsageOID.CLIENT_AUTH],
        days=days,
    )
    cert_file, key_file = Path(cert_file), Path(key_file)
    cert_file.parent.mkdir(parents=True, exist_ok=True)
    key_file.parent.mkdir(parents=True, exist_ok=True)
    cert_file.write_bytes(cert.public_bytes(Encoding.DER))
    key_file.touch(mode=0o600)
    key_file.chmod(0o600)
    key_file.write_bytes(cert_gen.dump_private_key_as_pem(key))
    return cert_file, key_file


# -- robopcs bridge opcua ------------------------------------------------------------------------
@dataclass(frozen=True)
class BridgeCliOptions:
    """The ``robopcs bridge opcua`` options (the CLI declares them, :func:`cli_main` runs)."""

    endpoint: str | None = None
    robot_id: int | None = None
    base: int | None = None
    length: int | None = None
    num_r_params: int | None = None
    channel: int = 1
    index_offset: int = 0
    poll_ms: float = MIN_POLL_MS
    read_mode: str = "range"
    user: str | None = None
    password: str | None = None
    security_policy: Literal["None", "Basic256Sha256"] = "None"
    security_mode: Literal["Sign", "SignAndEncrypt"] = "SignAndEncrypt"
    certificate: Path | None = None
    private_key: Path | None = None
    server_certificate: Path | None = None
    application_uri: str = DEFAULT_APPLICATION_URI
    namespace_uri: str = rparams.SINUMERIK_NAMESPACE_URI
    no_watchdog: bool = False
    make_certificate: bool = False
    host_name: str | None = None


def cli_main(args: BridgeCliOptions) -> int:
    """``robopcs bridge opcua``: serve the NC's R-parameter handshake until SIGINT/SIGTERM (or,
    with ``make_certificate``, write a client certificate and key); returns the exit code."""
    import os
    import signal
    import sys

    from app.config import get_settings

    t_start = time.perf_counter()
    settings = get_settings()
    if args.make_certificate:
        d = settings.data_dir
        cert = args.certificate or d / "robopcs-bridge.der"
        key = args.private_key or d / "robopcs-bridge.pem"
        make_certificate(cert, key, application_uri=args.application_uri, host_name=args.host_name)
        print(f"robopcs bridge: wrote {cert} (certificate, DER) and {key} (private key)")
        print(f"  application URI: {args.application_uri}")
        print("  copy the certificate into the NC's trusted list (docs/840d/README.md)")
        return 0
    if args.endpoint is None or args.robot_id is None:
        print("robopcs bridge: --endpoint and --robot-id are required", file=sys.stderr)
        return 2
    endpoint = args.endpoint
    logging.basicConfig(level=settings.log_level, format="%(asctime)s %(name)s %(message)s")
    logging.getLogger("asyncua").setLevel(logging.WARNING)
    password = args.password if args.password is not None else os.environ.get("ROBOPCS_NC_PASSWORD")
    layout = None
    try:
        if args.base is not None or args.length is not None or args.num_r_params is not None:
            layout = RBlockLayout(
                base=100 if args.base is None else args.base,
                length=rparams.DEFAULT_LENGTH if args.length is None else args.length,
                num_r_params=args.num_r_params,
            )
        security = SecurityConfig(
            policy=args.security_policy,
            mode=args.security_mode,
            certificate=args.certificate,
            private_key=args.private_key,
            server_certificate=args.server_certificate,
            application_uri=args.application_uri,
        )
    except ValueError as exc:
        print(f"robopcs bridge: {exc}", file=sys.stderr)
        return 2
    # started first: the service imports and the model load overlap the connection to the NC
    compute = ServiceCompute(args.robot_id, settings=settings, layout=layout)

    def config(lay: RBlockLayout) -> BridgeConfig:
        return BridgeConfig(
            endpoint=endpoint,
            layout=lay,
            channel=args.channel,
            index_offset=args.index_offset,
            poll_ms=args.poll_ms,
            user=args.user,
            password=password,
            read_mode=args.read_mode,
            security=security,
            namespace_uri=args.namespace_uri,
            watchdog=not args.no_watchdog,
        )

    try:
        cfg = config(layout or rparams.DEFAULT_LAYOUT)
    except ValueError as exc:
        compute.close()
        print(f"robopcs bridge: {exc}", file=sys.stderr)
        return 2
    rc = 0
    # the robot's stored layout is known once the start has read it: the bridge connects
    # meanwhile and waits for it before its first poll
    bridge = Bridge(cfg, compute, layout_from=None if layout is not None else compute.wait_layout)

    async def run() -> None:
        nonlocal rc
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, bridge.stop)
        task = asyncio.create_task(bridge.run())
        try:
            await asyncio.to_thread(compute.wait_ready)
        except Exception as exc:
            detail = getattr(exc, "detail", None) or f"{type(exc).__name__}: {exc}"
            print(f"robopcs bridge: {detail}", file=sys.stderr, flush=True)
            rc = 2
            bridge.stop()
        else:
            lay = compute.layout
            t = compute.timings
            print(
                f"robopcs bridge: robot {args.robot_id}, {args.endpoint}, R{lay.base}..R{lay.last}"
                f", polling every {cfg.poll_ms:g} ms; ready {time.perf_counter() - t_start:.2f} s"
                f" after start (service imports {t.get('imports_s', 0):.2f} s)",
                file=sys.stderr,
                flush=True,
            )
        await task

    try:
        asyncio.run(run())
    finally:
        compute.close()
    s = bridge.stats
    print(
        f"robopcs bridge: stopped; {s.answered} answered ({s.refused} with an error code), "
        f"{s.dropped_before_write} + {s.dropped_before_handshake} dropped (request changed "
        f"before writing / before the handshake), {s.connection_errors} connection errors",
        file=sys.stderr,
    )
    return rc
