"""Reading recordings back: check an .rrd file, open it in the rerun viewer, or render it
headless to a PNG."""

from __future__ import annotations

import os
from pathlib import Path

from quadsim.atomic import open_input, replaced_atomically
from quadsim.errors import RecordingError
from quadsim.record.plots import PNG
from quadsim.record.recording import RRD_MAGIC, TIMELINE

SCREENSHOT_SIZE = (1600, 900)  # px, the headless viewer's window
VIEWER_TIMEOUT = 120.0  # s, for the headless viewer to start, load and paint
VULKAN_HINT = ("headless rendering needs a Vulkan driver; on Debian/Ubuntu: "
               "apt-get install mesa-vulkan-drivers (software rendering, no GPU needed)")


def check_recording(path: str | Path) -> Path:
    """`path` if it is a readable rerun recording (.rrd), else RecordingError saying why."""
    import warnings

    path = Path(path)
    try:
        with open_input(path, RecordingError) as f:
            head = f.read(len(RRD_MAGIC) + 1)
    except OSError as e:
        raise RecordingError(f"{path}: cannot read the file ({e.strerror})") from None
    if not head.startswith(RRD_MAGIC):
        raise RecordingError(f"{path}: not a rerun recording (an .rrd file starts with "
                             f"{RRD_MAGIC.decode()!r}, this one with {head!r})")
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no footer": a streamed or old file, still viewable
        try:
            stores = RrdReader(path).recordings()
        except (RuntimeError, ValueError, OSError) as e:
            reason = str(e).replace(f"Failed to read RRD file at {path}: ", "")
            raise RecordingError(f"{path}: not a readable rerun recording ({reason})") from None
    if not stores:
        raise RecordingError(f"{path}: the file holds no recording (a blueprint only?)")
    return path


def rerun_executable() -> str:
    """The rerun viewer binary shipped with rerun-sdk (the one `rerun` on the PATH would run)."""
    import sys

    import rerun_cli

    base = Path(rerun_cli.__file__).parent
    if sys.platform == "darwin":
        candidates = [base / "Rerun.app" / "Contents" / "MacOS" / "Rerun", base / "rerun"]
    elif sys.platform.startswith("win"):
        candidates = [base / "rerun.exe"]
    else:
        candidates = [base / "rerun"]
    for candidate in candidates:
        if candidate.is_file():
            return str(candidate)
    raise RecordingError(f"the rerun viewer is missing from rerun-sdk (looked for "
                         f"{', '.join(map(str, candidates))}); reinstall rerun-sdk")


class NoDisplay(RecordingError):
    """No display to open a viewer on; `fix` names the headless way in the caller's terms."""

    def __init__(self, path: Path, fix: str = "quadsim.record.replay.screenshot(path, 'out.png')"):
        super().__init__(f"{path}: no display to open the viewer on (DISPLAY and WAYLAND_DISPLAY "
                         f"are unset); render it with {fix}")
        self.path = path


def view(path: str | Path) -> None:
    """Open the recording `path` in the rerun viewer and wait until the viewer is closed (an
    already running viewer gets the file instead, and this returns at once)."""
    import subprocess
    import sys

    path = check_recording(path)
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        raise NoDisplay(path)
    code = subprocess.run([rerun_executable(), str(path)]).returncode
    if code != 0:
        raise RecordingError(f"{path}: the rerun viewer exited with code {code}")


def screenshot(path: str | Path, out: str | Path, *, at: float | None = None,
               size: tuple[int, int] = SCREENSHOT_SIZE, timeout: float = VIEWER_TIMEOUT, force: bool = False) -> Path:
    """Render the recording `path` with its blueprint in a headless rerun viewer to the PNG `out`.

    at: the time cursor on `sim_time`, s (None: the end of the flight). size: (width, height) px.
    The viewer runs on a free port of 127.0.0.1 and is stopped afterwards; the PNG appears whole
    under `out` or not at all (an existing file that is not a PNG is left alone unless `force`).
    Raises RecordingError (e.g. when there is no Vulkan driver)."""
    import tempfile

    path = check_recording(path).resolve()
    out = Path(out)
    with replaced_atomically(out, RecordingError, kind=PNG, force=force) as tmp, tempfile.TemporaryFile() as log:
        viewer = _HeadlessViewer(path, size, log)
        try:
            viewer.render(tmp, at, timeout)
        except RecordingError:
            raise
        except Exception as e:  # the experimental ViewerClient raises RuntimeError and others
            raise viewer.failure(f"headless screenshot failed ({type(e).__name__}: {e})") from None
        finally:
            viewer.stop()
    return out


class _HeadlessViewer:
    """A rerun viewer without a window on a free port of 127.0.0.1, driven by rerun's (experimental)
    ViewerClient; its output goes to `log` so that a failure can say why."""

    def __init__(self, path: Path, size: tuple[int, int], log):
        import socket
        import subprocess

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        env = dict(os.environ)
        env.setdefault("WGPU_BACKEND", "vulkan")
        env.setdefault("RUST_LOG", "error")  # the viewer shows log lines as pop-ups in the picture
        env["RERUN_APP_ONLY"] = "true"  # what rerun's own spawn sets: no first-run analytics prompt
        self.path, self.log = path, log
        # The file goes on the command line, not through the client: then the viewer does not
        # announce its port in a pop-up that would show in the picture.
        self.proc = subprocess.Popen(
            [rerun_executable(), "--headless", "--bind", "127.0.0.1", "--port", str(self.port),
             "--hide-welcome-screen", "--window-size", f"{size[0]}x{size[1]}", str(path)],
            env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)

    def render(self, png: Path, at: float | None, timeout: float) -> None:
        import time

        from rerun.experimental import ViewerClient

        deadline = time.monotonic() + timeout
        client, state = None, None
        while state is None:  # until the viewer answers
            self._check(deadline, "start")
            try:
                client = ViewerClient.connect(f"rerun+http://127.0.0.1:{self.port}/proxy")
                state = client.get_state()
            except Exception:  # not listening yet
                time.sleep(0.05)
        while True:  # until the file has loaded
            rec = [r for r in state.recordings if r.store_id == state.active_recording]
            ends = [t.end for r in rec for t in r.timelines if t.name == TIMELINE]
            if rec and not state.loading and None not in ends:
                break
            self._check(deadline, "load the recording")
            time.sleep(0.05)
            state = client.get_state()
        if ends:
            end = ends[0] / 1e9
            client.set_time(TIMELINE, duration=end if at is None else min(max(at, 0.0), end),
                            play_state="paused")
        # The top panel holds the viewer's menu and its badges about this machine ("Software
        # rasterizer", "Docker"), nothing about the flight; the picture leaves it out.
        client.run_command("ui.toggle_top_panel")
        # The viewer fetches chunks on demand and eases plot axes into place: take pictures
        # until two in a row are the same.
        previous = None
        while True:
            picture = client.take_screenshot()
            if picture and picture == previous:
                break
            self._check(deadline, "settle on a picture")
            previous = picture
            time.sleep(0.2)
        png.write_bytes(picture)

    def _check(self, deadline: float, what: str) -> None:
        import time

        if self.proc.poll() is not None:
            raise self.failure(f"the headless rerun viewer exited with code {self.proc.returncode}")
        if time.monotonic() > deadline:
            raise self.failure(f"the headless rerun viewer did not {what} in time")

    def failure(self, what: str) -> RecordingError:
        """RecordingError naming `what` went wrong, with the viewer's last words and a hint."""
        self.log.flush()
        self.log.seek(0)
        lines = [ln.strip() for ln in self.log.read().decode(errors="replace").splitlines()
                 if ln.strip() and "XDG_RUNTIME_DIR" not in ln]
        # The reason is the panic message or an error line, not the last one (a bug-report link).
        reasons = ([ln.split("panicked at ", 1)[1].strip("'") for ln in lines if "panicked at " in ln]
                   or [ln for ln in lines if "error" in ln.lower()] or lines[-1:])
        detail = f": {reasons[0]}" if reasons else ""
        graphics = any(w in ln.lower() for ln in lines for w in ("adapter", "vulkan", "wgpu"))
        return RecordingError(f"{self.path}: {what}{detail}" + (f"; {VULKAN_HINT}" if graphics else ""))

    def stop(self) -> None:
        import subprocess

        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
