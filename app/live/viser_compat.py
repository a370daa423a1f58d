"""Everything of viser (1.1.1), asyncio and websockets beyond their public API, in one place.

No other module of ``app/`` touches a private attribute of theirs; this one relies on:

1. The bundled client page (one self-contained ``index.html``): we serve it under our own path.
2. The websocket request path of a client: our relay connects to viser's internal loopback port with
   ``/maglev/<preset>/<session id>?lang=..`` so that ``on_client_connect`` can tell which lab session
   the new client belongs to (viser's ``WebsockServer._live_connections``, websockets'
   ``ServerConnection.request.path``).
3. The per-frame fast paths (:func:`set_position`, :func:`set_uplot_data`, :func:`set_markdown`,
   :func:`set_gui_value`), the count of a client's queued messages (:func:`queued_messages`) and how far
   its socket has taken them (:func:`send_progress`): a handle's ``_impl`` state, its API's message
   queue, viser's message classes, the client's buffer. A client's own connection (:func:`limit_send_buffer`,
   :func:`close_client`): viser's ``_live_connections`` and its loop.
4. The thread-safe message event (:class:`LoopSafeEvent`: asyncio.Event's ``_value``/``_waiters``,
   the client's ``AsyncMessageBuffer``) and the frame batch (:class:`FrameBatch`: the buffer's atomic state).

The exact list, each internal by name, is :data:`INTERNALS`; :func:`check_internals` checks it against
the installed viser at the lab's start-up (``LabManager.start``). What is missing is logged as a warning
and reported by ``/healthz`` (``viser_fast_paths``, ``viser_missing``); the code that needs it then uses
viser's public API (slower: the fast paths) or viser's own event (the race :class:`LoopSafeEvent` fixes
comes back), never silently. tests/test_viser_compat.py fails when a viser upgrade removes one.
"""

from __future__ import annotations

import json
import logging
from functools import lru_cache
from pathlib import Path

import numpy as np
import viser

log = logging.getLogger("maglev.live")

SUBPROTOCOL = f"viser-v{viser.__version__}"


def client_page_path() -> Path:
    return Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"


@lru_cache(maxsize=1)
def client_page() -> bytes:
    return client_page_path().read_bytes()


#: Texts viser's client shows of its own (viser 1.1.1, client/src: the connection status, the
#: BrowserWarning notice a school PC without GPU acceleration gets), in pt-BR. viser has no option to
#: translate or hide them; :data:`CLIENT_PATCH` replaces them in the page as they appear.
CLIENT_TEXTS_PT = {
    "Connected": "Conectado",
    "Disconnected": "Desconectado",
    "Connecting...": "Conectando…",
    # not connected while the page has no focus (viser then stops retrying; a click on the lab retries)
    "Inactive": "Sem conexão: clique aqui para reconectar",
    "Connection rejected": "Conexão recusada",
    "Software WebGL rendering detected": "O 3D está sendo desenhado sem placa de vídeo",
    ("WebGL is running in software mode, not on your GPU. Performance may be degraded. If this is unexpected,"
     " check that hardware acceleration is enabled in your browser settings."):
        "O navegador desenha o 3D pelo processador (sem aceleração de hardware). O laboratório manda a"
        " este navegador só os quadros que ele consegue desenhar: a esfera e os gráficos podem andar aos"
        " saltos; a simulação, os controles e as medições seguem em tempo real no servidor.",
    # the panel behind the gear (ServerControls.tsx, DevSettingsPanel.tsx): viser's diagnostics
    "Configuration & diagnostics": "Configuração e diagnóstico",
    "Return to GUI": "Voltar aos controles",
    "Server URL": "Endereço do servidor (não altere)",
    "Save Canvas": "Salvar imagem do 3D",
    "Reset View": "Restaurar a vista",
    "Orbit Origin Tool": "Centro da órbita da câmera",
    "Show tool for setting the look-at point and": "Mostra a ferramenta que escolhe o ponto para onde",
    "up direction of the camera.": "a câmera olha e a sua direção para cima.",
    "This can be used to set the origin of the": "Serve para escolher o centro em torno do qual",
    "camera's orbit controls.": "a câmera gira.",
    "Dev Settings": "Opções de desenvolvedor",
    "Dark Mode": "Modo escuro",
    "WebGL Stats": "Estatísticas do WebGL",
    "Show Viser Logo": "Mostrar o logotipo do viser",
    "Log Camera to Console": "Registrar a câmera no console",
    "Show Orbit Crosshair": "Mostrar a mira da órbita",
    "Device Pixel Ratio": "Densidade de pixels",
    "Adaptive": "Adaptativa",
    "Reset Panel Layout": "Restaurar a disposição dos painéis",
    "Discard any panel rearrangement and restore the layout the server set.":
        "Desfaz os painéis movidos e volta à disposição do laboratório.",
    "Scene tree": "Árvore da cena",
    "Hierarchical view of all objects in the 3D scene.": "Todos os objetos da cena 3D, em árvore.",
    "Use to override visibility and properties.": "Serve para mostrar, esconder ou alterar cada um.",
    "Toggle visibility override": "Mostrar ou esconder",
    "Clear visibility override": "Voltar à visibilidade original",
    "Close props": "Fechar propriedades",
}

#: viser's own texts that read as code or say nothing to a student in an English lab (a pt lab: CLIENT_TEXTS_PT)
CLIENT_TEXTS_EN = {
    "Inactive": "Not connected: click here to reconnect",
}

#: What a student never sees of viser's panel behind the gear ("Configuração e diagnóstico"), hidden
#: by :data:`CLIENT_PATCH` (viser 1.1.1 has no option for either; its ``configure_theme`` hides only the
#: share button and the logo): the server-address box (the relay's ``ws://.../lab/<preset>/<session>``,
#: an address a student must not change) and the scene tree (viser's node names, ``/WorldAxes``,
#: ``/coil``, ``/sphere``: a developer's view of the scene). Both are also shown by viser while the page
#: has no controls (connecting, disconnected).
HIDDEN_CSS = ("[class*='mantine-TextInput-root']:has(input[value^='ws://']),"
              "[class*='mantine-TextInput-root']:has(input[value^='wss://']),"
              "[data-maglev-hidden]{display:none!important}")

#: On a phone (a lab narrower than 700 px: the worksheet's "Laboratório" tab) the software-rendering notice
#: sits at the top of the lab and shows only its title: at the bottom it covered Rodar/Pausar until
#: closed; ``data-maglev-close`` marks that notice (:data:`CLIENT_PATCH`'s ``later``).
NARROW_CSS = ("@media (max-width:700px){[class*='mantine-Notifications-root']{top:6px!important;bottom:auto!important}"
              "[data-maglev-close] [class*='mantine-Notification-description']{display:none}}")

#: The label of the hidden number each live view stamps its frames into (:func:`set_gui_value`); the
#: client page's script (:data:`CLIENT_PATCH`) finds it by this label and sends each stamp back, negated,
#: once the page has drawn that frame (app/live/view.py holds back frames the browser has not drawn).
FRAME_ACK_LABEL = "maglev-frame-ack"

#: Least milliseconds between two acknowledgements of one page: a browser drawing 60 frames a second
#: sends ten a second (one viser callback each on the server).
ACK_INTERVAL_MS = 100

#: A script for the head of the client page: in Portuguese (the page's ``?lang=``, else the
#: ``maglev_lang`` cookie, else the browser's language, as the service picks) viser's own texts are
#: shown in pt-BR; in both languages the software-rendering notice sits at the bottom of the screen
#: (at the top it covered the right panel's tabs and took the clicks meant for them) and closes by
#: itself after 12 s; every ``Intl.NumberFormat`` (uPlot's axes and legends) writes numbers in the
#: lab's language without grouping. Relies on viser's Mantine notifications (class names ``mantine-Notification*``);
#: tests/test_app_browser.py checks it in the browser.
#:
#: Two more keep the page answering on a PC without a GPU driver (tests/test_page_responsive_browser.py):
#:
#: * 2D canvases (uPlot's plots) are drawn by the CPU (``willReadFrequently``). Through software WebGL
#:   (SwiftShader) an accelerated 2D canvas waits on the GPU process: the worksheet page with its lab
#:   beside the text at 1366x768 answered a script call in 7,5 s after 12 s and 23 s after 75 s, its
#:   100 ms timer fired 11 times in 40 s; with CPU canvases, 9-25 ms and 55 frames/s (same machine,
#:   /tmp probe of this change, Chromium 156). Four 450x150 plots cost the CPU little on any PC.
#: * Flow control: viser's websocket lives in a Worker that hands every batch to the page; a page
#:   slower than the server's frames fell behind for good (its message tasks queued without bound).
#:   The Worker is wrapped: the page sends back the newest frame stamp it has drawn (a requestAnimationFrame
#:   after the batch that carried it, at most every ACK_INTERVAL_MS), and the server sends a view a new
#:   frame only while few are undrawn (app/live/view.py, FRAME_WINDOW).
CLIENT_PATCH = (
    b"<style>[class*='mantine-Notifications-root']{top:auto!important;bottom:12px!important}"
    + HIDDEN_CSS.encode("ascii") + NARROW_CSS.encode("ascii") + b"</style><script>"
    + ("""(function () {
  var getContext = HTMLCanvasElement.prototype.getContext;
  HTMLCanvasElement.prototype.getContext = function (type, options) {
    if (type === "2d") options = Object.assign({willReadFrequently: true}, options || {});
    return getContext.call(this, type, options);
  };
  var ACK = %s, EVERY = %d, NativeWorker = window.Worker;
  function LabWorker(url, options) {
    var w = new NativeWorker(url, options), uuid = null, seen = 0, sent = 0, last = -1e9, armed = false;
    function ack() {
      armed = false;
      if (uuid === null || seen <= sent) return;
      var wait = last + EVERY - performance.now();
      if (wait > 0) { armed = true; setTimeout(function () { requestAnimationFrame(ack); }, wait); return; }
      last = performance.now(); sent = seen;
      w.postMessage({type: "send", message: {type: "GuiUpdateMessage", uuid: uuid, updates: {value: -seen}}});
    }
    w.addEventListener("message", function (ev) {
      var d = ev.data;
      if (!d || d.type !== "message_batch") { if (d && d.type === "connected") { uuid = null; seen = sent = 0; } return; }
      for (var i = 0; i < d.messages.length; i++) {
        var m = d.messages[i];
        if (m.type === "GuiNumberMessage" && m.props && m.props.label === ACK) { uuid = m.uuid; seen = sent = 0; }
        else if (m.type === "GuiUpdateMessage" && m.uuid === uuid && m.updates && typeof m.updates.value === "number")
          seen = Math.max(seen, m.updates.value);
      }
      if (seen > sent && !armed) { armed = true; requestAnimationFrame(function () { setTimeout(ack, 0); }); }
    });
    return w;
  }
  LabWorker.prototype = NativeWorker.prototype;
  window.Worker = LabWorker;
})();
(function () {
  var q = new URLSearchParams(location.search).get("lang");
  var c = (document.cookie.match(/(?:^|; )maglev_lang=(pt|en)/) || [])[1];
  var lang = q === "pt" || q === "en" ? q : c || ((navigator.language || "pt").toLowerCase().indexOf("en") === 0 ? "en" : "pt");
  var PT = %s, EN = %s, TREE = "Scene tree";
  // uPlot formats axis ticks and legend values with `new Intl.NumberFormat(navigator.language)`,
  // made once when it loads: in a pt-BR browser 2500 read "2.500" (2.5 to a student), in an English
  // one on a Portuguese lab a decimal point. Every number format of this page follows the lab's
  // language, without grouping (viser's uPlot options are JSON: no formatter can be passed).
  var NF = Intl.NumberFormat, LOC = lang === "pt" ? "pt-BR" : "en-US";
  var LabNF = function (locales, options) {
    var o = Object.assign({}, options || {});
    if (o.useGrouping === undefined) o.useGrouping = false;
    return new NF(LOC, o);
  };
  LabNF.prototype = NF.prototype;
  LabNF.supportedLocalesOf = NF.supportedLocalesOf;
  Intl.NumberFormat = LabNF;
  var SOFT = "Software WebGL rendering detected";
  function fix(node) {
    if (node.nodeType === 3) {
      var t = node.nodeValue.trim();
      if (t === SOFT || t === PT[SOFT]) later(node.parentElement);
      if (t === TREE || t === PT[TREE]) hide(node.parentElement);
      if (lang === "pt" && PT.hasOwnProperty(t)) node.nodeValue = PT[t];
      else if (lang === "en" && EN.hasOwnProperty(t)) node.nodeValue = EN[t];
      return;
    }
    if (node.nodeType !== 1) return;
    var w = document.createTreeWalker(node, NodeFilter.SHOW_TEXT), n;
    while ((n = w.nextNode())) if (n.nodeValue.length < 300) fix(n);
  }
  // the scene tree: its title's block (the title and the table) and the divider above it
  function hide(title) {
    var block = title && title.parentElement;
    if (!block || block.dataset.maglevHidden) return;
    block.dataset.maglevHidden = "1";
    var above = block.previousElementSibling;
    if (above && /Divider/.test(above.className)) above.dataset.maglevHidden = "1";
  }
  function later(el) {
    var box = el && el.closest("[class*='mantine-Notification-root']");
    if (!box || box.dataset.maglevClose) return;
    box.dataset.maglevClose = "1";
    setTimeout(function () {
      var b = box.querySelector("[class*='mantine-Notification-closeButton']");
      if (b) b.click();
    }, 12000);
  }
  new MutationObserver(function (ms) {
    for (var i = 0; i < ms.length; i++) {
      var m = ms[i];
      if (m.type === "characterData") fix(m.target);
      else for (var j = 0; j < m.addedNodes.length; j++) fix(m.addedNodes[j]);
    }
  }).observe(document.documentElement, {childList: true, subtree: true, characterData: true});
})();""" % (json.dumps(FRAME_ACK_LABEL), ACK_INTERVAL_MS, json.dumps(CLIENT_TEXTS_PT, ensure_ascii=False),
                    json.dumps(CLIENT_TEXTS_EN, ensure_ascii=False))).encode("utf-8")
    + b"</script>")


def request_path(server: "viser.ViserServer", client: "viser.ClientHandle") -> str | None:
    """The path (with query) of the websocket request that made ``client``, or None if unknown."""
    ws_server = getattr(server, "_websock_server", None)
    live = getattr(ws_server, "_live_connections", None)
    if not isinstance(live, dict):
        _fell_back("request_path")
        return None
    conn = live.get(client.client_id)
    request = getattr(conn, "request", None)
    return getattr(request, "path", None)


def is_removed(handle) -> bool:
    """True if viser has removed this GUI or scene handle (a rebuild removed its folder); viser 1.1.1 has
    no public flag, only ``handle._impl.removed``."""
    return bool(getattr(getattr(handle, "_impl", None), "removed", False))


# ---------------------------------------------------------------------------------------------
# Per-frame fast paths. Assigning ``handle.position`` or ``uplot.data`` goes through viser's generic
# validation (type-hint casting, ``np.allclose``): ~90-110 us each, most of a frame's cost with many
# students. The live lab sends the same messages directly through the handle's own queue (the
# scene path keeps viser's per-client owner stamp). If viser's internals differ they use the public
# setters, counted in :data:`COUNTS` and logged once per path; tests/test_viser_compat.py checks the
# fast paths are the ones in use with a real viser server and a real websocket client.
# ---------------------------------------------------------------------------------------------
try:
    from viser import _messages as _vm

    _SetPosition = _vm.SetPositionMessage
    _GuiUpdate = _vm.GuiUpdateMessage
except (ImportError, AttributeError):  # pragma: no cover - another viser
    _SetPosition = _GuiUpdate = None

#: Calls of each path since the process started: ``"<name>"`` took the fast path, ``"<name>:fallback"``
#: went through viser's public API although the handle was live (internals missing). A diagnostic
#: (increments from several step threads may be lost), read by the tests and by :func:`problems`.
COUNTS: dict[str, int] = {}
_warned: set[str] = set()


def _took(path: str) -> None:
    COUNTS[path] = COUNTS.get(path, 0) + 1


def _fell_back(path: str) -> None:
    key = path + ":fallback"
    COUNTS[key] = COUNTS.get(key, 0) + 1
    if path not in _warned:
        _warned.add(path)
        log.warning("viser %s: %s falls back to viser's public API (viser's internals differ; see /healthz)",
                    viser.__version__, path)


def set_position(handle, xyz: tuple[float, float, float]) -> None:
    impl = getattr(handle, "_impl", None)
    if getattr(impl, "removed", False):
        handle.position = xyz  # viser's own answer for a removed node
        return
    queue = getattr(getattr(impl, "api", None), "_queue_scene_message", None)
    if _SetPosition is None or queue is None:
        _fell_back("set_position")
        handle.position = xyz
        return
    pos = (float(xyz[0]), float(xyz[1]), float(xyz[2]))
    impl.position[:] = pos
    queue(_SetPosition(impl.name, pos))
    _took("set_position")


_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))


def set_uplot_data(handle, data: tuple) -> None:
    """``handle.data = data`` without viser's generic checks; float32 and float64 arrays pass as they are."""
    impl = getattr(handle, "_impl", None)
    if getattr(impl, "removed", False):
        handle.data = data
        return
    gui_api = getattr(impl, "gui_api", None)
    iface = getattr(gui_api, "_websock_interface", None)
    if _GuiUpdate is None or iface is None:
        _fell_back("set_uplot_data")
        handle.data = data
        return
    arrays = tuple(a if isinstance(a, np.ndarray) and a.dtype in _FLOATS and a.flags.c_contiguous
                   else np.ascontiguousarray(a, dtype=np.float64) for a in data)
    impl.props.data = arrays
    iface.queue_message(_GuiUpdate(impl.uuid, {"data": arrays}))
    _took("set_uplot_data")


def set_markdown(handle, content: str) -> None:
    """``handle.content = content`` for text without images (the live readout, 5 times a second).

    viser's setter scans the text for images and goes through its generic property checks; this
    queues the same ``GuiUpdateMessage`` of ``_markdown`` directly (skipped when the text is unchanged).
    """
    impl = getattr(handle, "_impl", None)
    if getattr(impl, "removed", False) or "![" in content:
        handle.content = content  # a removed handle: viser's own answer; images: viser's parser
        return
    gui_api = getattr(impl, "gui_api", None)
    iface = getattr(gui_api, "_websock_interface", None)
    props = getattr(impl, "props", None)
    if _GuiUpdate is None or iface is None or not hasattr(props, "_markdown"):
        _fell_back("set_markdown")
        handle.content = content
        return
    _took("set_markdown")
    if props._markdown == content:
        return
    object.__setattr__(handle, "_content", content)  # what ``handle.content`` reads back
    props._markdown = content
    iface.queue_message(_GuiUpdate(impl.uuid, {"_markdown": content}))


def set_gui_value(handle, value: float) -> None:
    """``handle.value = value`` for a number input without viser's checks or update callbacks (the frame
    stamp, every frame): the same ``GuiUpdateMessage`` of ``value``, queued directly."""
    impl = getattr(handle, "_impl", None)
    if getattr(impl, "removed", False):
        return  # a removed stamp has no client to reach
    gui_api = getattr(impl, "gui_api", None)
    iface = getattr(gui_api, "_websock_interface", None)
    if _GuiUpdate is None or iface is None or not hasattr(impl, "value"):
        _fell_back("set_gui_value")
        handle.value = value
        return
    impl.value = float(value)
    iface.queue_message(_GuiUpdate(impl.uuid, {"value": float(value)}))
    _took("set_gui_value")


def queued_messages(client) -> int | None:
    """Messages viser holds for ``client`` that its websocket has not taken yet (its per-client buffer
    drops each as it is sent, and keeps only the newest of repeated updates), or None if unknown."""
    buf = _buffer_of(client)
    held = getattr(buf, "message_from_id", None)
    return len(held) if isinstance(held, dict) else None


def send_progress(client) -> tuple[int, int] | None:
    """``(taken, newest)``: the number of the last message ``client``'s websocket has taken from viser's
    buffer for it (its window generator's cursor, which stays put while the socket does not drain) and of
    the newest one queued; None if unknown (viser's internals differ, or its sender has not started)."""
    buf = _buffer_of(client)
    cursors = getattr(buf, "generator_cursors", None)
    counter = getattr(buf, "message_counter", None)
    if not isinstance(cursors, dict) or not isinstance(counter, int):
        return None
    taken = cursors.get(client.client_id)
    return None if taken is None else (int(taken), counter - 1)


def _connection_of(server, client):
    live = getattr(getattr(server, "_websock_server", None), "_live_connections", None)
    return live.get(client.client_id) if isinstance(live, dict) else None


def limit_send_buffer(server, client, nbytes: int) -> bool:
    """Lock the kernel send buffer of viser's socket to ``client`` (its connection from our relay, on
    loopback) at ``nbytes``; False if not done. Autotuned it grew to megabytes: a browser that stops
    reading then had seconds of frames parked between viser and the relay before viser saw it."""
    import socket

    conn = _connection_of(server, client)
    sock = getattr(getattr(conn, "transport", None), "get_extra_info", lambda _k: None)("socket")
    if sock is None:
        return False
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, int(nbytes))
    except OSError:
        return False
    return True


def close_client(server, client) -> bool:
    """Close viser's websocket to ``client`` (from any thread; it returns at once). False if not done."""
    conn = _connection_of(server, client)
    loop = getattr(getattr(server, "_websock_server", None), "_background_event_loop", None)
    if conn is None or loop is None or not callable(getattr(conn, "close", None)):
        return False
    try:
        asyncio.run_coroutine_threadsafe(conn.close(), loop)
    except RuntimeError:  # the loop is closed (shutdown)
        return False
    return True


# ---------------------------------------------------------------------------------------------
# A client's message event, safe to set from another thread. viser's ``AsyncMessageBuffer.push``
# calls ``message_event.set()`` directly from the thread that queues (our frame loop), besides
# scheduling it on the loop. ``asyncio.Event.set`` iterates the event's waiter deque while the loop
# thread may add or remove a waiter: seen in a 30-minute, 60-session soak as "RuntimeError: deque
# mutated during iteration", after which the event stayed set with its waiter never woken, and that
# student's frames stopped for good (0 frames/s). This event marks itself set at once (viser reads
# ``is_set`` synchronously) and wakes its waiters on the loop's own thread.
# ---------------------------------------------------------------------------------------------
import asyncio  # noqa: E402
import threading  # noqa: E402


class LoopSafeEvent(asyncio.Event):
    """``set()`` from any thread; the waiters are only ever touched on the loop's own thread.

    From another thread it marks itself set at once and, unless the buffer is inside an atomic
    block (whose end sets the event on the loop anyway), schedules one wake-up on the loop; wake-ups
    already pending are not scheduled again (a frame queues several messages: one self-pipe write
    each made frames ~2x dearer in a first version).
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, buffer=None):
        super().__init__()
        self._home = loop
        self._buffer = buffer
        self._home_thread: int | None = None  # the loop's thread, learned on its first wake-up
        self._pending = False

    def set(self) -> None:
        self._value = True
        if threading.get_ident() == self._home_thread:
            self._wake()
            return
        if self._buffer is not None and getattr(self._buffer, "atomic_counter", 0) > 0:
            return  # atomic_end sets it on the loop
        if not self._pending:
            self._pending = True
            try:
                self._home.call_soon_threadsafe(self._wake)
            except RuntimeError:  # the loop is closed (shutdown): nobody waits any more
                pass

    def _wake(self) -> None:
        self._home_thread = threading.get_ident()
        self._pending = False
        if self._value:
            for fut in list(self._waiters):
                if not fut.done():
                    fut.set_result(True)


def _buffer_of(client):
    """The client's viser message buffer (``AsyncMessageBuffer``), or None if viser's internals differ."""
    get = getattr(getattr(client, "_websock_connection", None), "get_message_buffer", None)
    return get() if get is not None else None


def make_message_event_thread_safe(client) -> bool:
    """Give ``client``'s message buffer a :class:`LoopSafeEvent`. False if not done (viser's internals
    differ, or the loop is closed): the caller logs and reports it (the client keeps viser's own event,
    whose race can stop its frames for good)."""
    buf = _buffer_of(client)
    loop = getattr(buf, "event_loop", None)
    old = getattr(buf, "message_event", None)
    if isinstance(old, LoopSafeEvent):
        return True  # already done
    if loop is None or not isinstance(old, asyncio.Event):
        return False
    new = LoopSafeEvent(loop, buf)
    if old.is_set():
        new._value = True
    buf.message_event = new
    try:  # a producer already waiting on the old event: wake it (it then waits on the new one)
        loop.call_soon_threadsafe(old.set)
    except RuntimeError:
        return False
    return True


# ---------------------------------------------------------------------------------------------
# Frames released together. viser's ``client.atomic()`` ends each frame with a
# ``call_soon_threadsafe``: a write to the event loop's self-pipe that, when the loop sleeps, wakes
# its thread (measured in this VM: 15 us of the caller's CPU, 45 us wall, then the loop's own
# wake-up and a GIL hand-off). A pass of the frame loop makes one frame per session; a FrameBatch
# holds each frame's buffer in the same atomic state viser uses and wakes the loop once for all.
# ---------------------------------------------------------------------------------------------
import contextlib  # noqa: E402


_BATCH_PARTS = ("atomic_start", "atomic_counter", "buffer_lock", "event_loop", "message_event")


def _set_events(buffers) -> None:
    """On the loop's thread: wake the producers waiting on these buffers."""
    for buf in buffers:
        ev = buf.message_event
        if isinstance(ev, LoopSafeEvent):
            ev._value = True
            ev._wake()  # here, on the loop (it learns its thread), not another hop through call_soon
        else:
            ev.set()


class FrameBatch:
    """Frames made by one thread in one go, handed to viser's loop with a single wake-up.

    ``with batch.frame(client):`` is ``client.atomic()`` without the wake-up at its end (the frame is
    complete, so viser may send it whenever its loop runs); :meth:`release` wakes each loop once.
    Not shared between threads.
    """

    def __init__(self):
        self._held: list = []

    @contextlib.contextmanager
    def frame(self, client):
        buf = _buffer_of(client)
        if buf is None or not all(hasattr(buf, a) for a in _BATCH_PARTS):
            _fell_back("frame_batch")
            with client.atomic():  # another viser: its own atomic block, one wake-up per frame
                yield
            return
        buf.atomic_start()  # viser's own start; only its end (which wakes the loop) is replaced
        try:
            yield
        finally:
            with buf.buffer_lock:
                buf.atomic_counter -= 1
            self._held.append(buf)

    def release(self) -> None:
        held, self._held = self._held, []
        by_loop: dict = {}
        for buf in held:
            by_loop.setdefault(buf.event_loop, []).append(buf)
        for loop, bufs in by_loop.items():
            try:
                loop.call_soon_threadsafe(_set_events, bufs)
            except RuntimeError:  # the loop is closed (shutdown): nobody waits any more
                pass


# ---------------------------------------------------------------------------------------------
# The start-up check: every internal above, by name, against the installed viser.
# ---------------------------------------------------------------------------------------------
import dataclasses  # noqa: E402
import inspect  # noqa: E402


def _fields(cls) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else set()


def _has_field(module: str, cls: str, name: str):
    def check(server) -> bool:
        import importlib

        return name in _fields(getattr(importlib.import_module(module), cls))
    return check


def _has_callable(module: str, cls: str, name: str):
    def check(server) -> bool:
        import importlib

        return callable(getattr(getattr(importlib.import_module(module), cls), name, None))
    return check


def _event_internals(server) -> bool:
    ev = asyncio.Event()
    if not (isinstance(getattr(ev, "_value", None), bool) and hasattr(ev, "_waiters")):
        return False
    ev._value = True  # is_set() reads it (LoopSafeEvent marks itself set this way)
    return ev.is_set()


def _markdown_content(server) -> bool:
    cls = viser.GuiMarkdownHandle
    return isinstance(getattr(cls, "content", None), property) and \
        "_content" in inspect.signature(cls.__init__).parameters


def _live_connections(server) -> bool:
    return isinstance(getattr(getattr(server, "_websock_server", None), "_live_connections", None), dict)


def _gui_websock_interface(server) -> bool:
    return callable(getattr(getattr(server.gui, "_websock_interface", None), "queue_message", None))


def _client_websock_connection(server) -> bool:
    # set in ClientHandle.__init__ (no client exists at start-up): read from its source
    return "self._websock_connection" in inspect.getsource(viser.ClientHandle.__init__)


_H, _G, _M, _B = "viser._scene_handles", "viser._gui_handles", "viser._messages", "viser.infra._async_message_buffer"

#: Every internal of viser, asyncio and websockets this module relies on: (name, what uses it, check).
#: The one list: :func:`check_internals` runs it, the module's docstring points here.
INTERNALS: tuple[tuple[str, str, object], ...] = (
    ("viser.ViserServer._websock_server._live_connections", "request_path", _live_connections),
    ("websockets.http11.Request.path", "request_path", _has_field("websockets.http11", "Request", "path")),
    ("viser._messages.SetPositionMessage(name, position, owner)", "set_position",
     lambda s: {"name", "position", "owner"} <= _fields(_vm.SetPositionMessage)),
    ("viser._messages.GuiUpdateMessage(uuid, updates)", "set_uplot_data, set_markdown",
     lambda s: {"uuid", "updates"} <= _fields(_vm.GuiUpdateMessage)),
    (f"{_H}._SceneNodeHandleState.name", "set_position", _has_field(_H, "_SceneNodeHandleState", "name")),
    (f"{_H}._SceneNodeHandleState.position", "set_position", _has_field(_H, "_SceneNodeHandleState", "position")),
    (f"{_H}._SceneNodeHandleState.api", "set_position", _has_field(_H, "_SceneNodeHandleState", "api")),
    (f"{_H}._SceneNodeHandleState.removed", "set_position, is_removed",
     _has_field(_H, "_SceneNodeHandleState", "removed")),
    ("viser._scene_api.SceneApi._queue_scene_message", "set_position",
     _has_callable("viser._scene_api", "SceneApi", "_queue_scene_message")),
    (f"{_G}._GuiHandleState.uuid", "set_uplot_data, set_markdown, set_gui_value",
     _has_field(_G, "_GuiHandleState", "uuid")),
    (f"{_G}._GuiHandleState.value", "set_gui_value", _has_field(_G, "_GuiHandleState", "value")),
    (f"{_B}.AsyncMessageBuffer.message_from_id", "queued_messages", _has_field(_B, "AsyncMessageBuffer", "message_from_id")),
    *((f"{_B}.AsyncMessageBuffer.{f}", "send_progress", _has_field(_B, "AsyncMessageBuffer", f))
      for f in ("generator_cursors", "message_counter")),
    ("viser.infra.WebsockServer._background_event_loop", "close_client",
     lambda s: hasattr(getattr(s, "_websock_server", None), "_background_event_loop")),
    (f"{_G}._GuiHandleState.gui_api", "set_uplot_data, set_markdown", _has_field(_G, "_GuiHandleState", "gui_api")),
    (f"{_G}._GuiHandleState.props", "set_uplot_data, set_markdown", _has_field(_G, "_GuiHandleState", "props")),
    (f"{_G}._GuiHandleState.removed", "set_uplot_data, set_markdown, is_removed",
     _has_field(_G, "_GuiHandleState", "removed")),
    ("viser.GuiApi._websock_interface.queue_message", "set_uplot_data, set_markdown", _gui_websock_interface),
    ("viser._messages.GuiUplotProps.data", "set_uplot_data", _has_field(_M, "GuiUplotProps", "data")),
    ("viser._messages.GuiMarkdownProps._markdown", "set_markdown", _has_field(_M, "GuiMarkdownProps", "_markdown")),
    ("viser.GuiMarkdownHandle._content", "set_markdown", _markdown_content),
    ("viser.ClientHandle._websock_connection", "LoopSafeEvent, FrameBatch", _client_websock_connection),
    ("viser.infra.WebsockClientConnection.get_message_buffer", "LoopSafeEvent, FrameBatch",
     _has_callable("viser.infra", "WebsockClientConnection", "get_message_buffer")),
    *((f"{_B}.AsyncMessageBuffer.{f}", "FrameBatch" if f == "buffer_lock" else "LoopSafeEvent, FrameBatch",
       _has_field(_B, "AsyncMessageBuffer", f))
      for f in ("event_loop", "message_event", "atomic_counter", "buffer_lock")),
    (f"{_B}.AsyncMessageBuffer.atomic_start", "FrameBatch", _has_callable(_B, "AsyncMessageBuffer", "atomic_start")),
    ("asyncio.Event._value, asyncio.Event._waiters", "LoopSafeEvent", _event_internals),
)

#: what the last :func:`check_internals` found missing (reported by :func:`problems`)
MISSING: list[str] = []


def check_internals(server: "viser.ViserServer") -> list[str]:
    """The internals of :data:`INTERNALS` the installed viser (``server``: a running one) lacks, each named
    with what falls back without it; [] when every fast path can be used. Kept for :func:`problems`."""
    missing = []
    for name, used_by, check in INTERNALS:
        try:
            ok = bool(check(server))
        except Exception:  # an import, a class or an attribute gone: missing
            ok = False
        if not ok:
            missing.append(f"{name} (used by {used_by})")
    MISSING[:] = missing
    return missing


def problems() -> list[str]:
    """What this process's adapter could not do as designed: the internals found missing at start-up and
    the paths that fell back at run time (with their counts); [] when every fast path is in use."""
    out = list(MISSING)
    out += [f"{k.split(':')[0]} fell back to viser's public API {n} times" for k, n in sorted(COUNTS.items())
            if k.endswith(":fallback")]
    return out
