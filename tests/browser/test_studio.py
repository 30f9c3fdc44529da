"""The studio as a person meets it: ``rdkit-dance studio`` in headless Chromium.

One test walks the whole page in the order a hobbyist would, with the real command started
as a subprocess (Voilà serving the toolkit's widgets):

- the page is there (the time from the command to a usable page is measured);
- a second tab gets a session of its own (its own kernel: another session id, no song);
- a real song is uploaded through the file input (a shared CC BY recording when the
  checkout has one, else the bundled excerpt);
- a beat in the middle is clicked, a candidate key motion picked and pinned, the rest
  re-walked with another seed: the pinned beat keeps its key motion, other beats change;
- generate: the 3-D player appears and gets the lessons' player checks
  (``test_lessons.check_player``): a clean picture, scrub latency, seeking moves the music,
  play moves the picture with the music, the audio/picture offset (figures in ``FIGURES``);
- BVH export: the download parses with the ``bvh`` package (an independent reader), with
  the song's length in frames at 60 fps; MP4 export: the download is an MP4 (``ftyp``);
- bad input: a file that is not audio, one over the upload cap and a silent song each get a
  one-line message in the page, no traceback, and the page keeps working;
- throughout, no SEVERE console message and no traceback in the server's log; Ctrl-C stops
  the server, which removes its run folder.

Screenshots go to ``$RDKIT_DANCE_STUDIO_SHOTS`` when set (docs/studio.md uses them).
Run: ``python -m pytest tests/browser`` (minutes; needs Debian's chromium + chromium-driver).
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import wave
from pathlib import Path

import pytest

from lab_ui import ROOT, free_port, severe_console_errors
from test_lessons import FIGURES, check_player

#: The whole CC BY recording (61.5 s), when the checkout sits beside the shared data:
#: ``RDKIT_DANCE_STUDIO_LONG_SONG=1`` uploads it (docs/studio.md's figures). By default the
#: test uploads the first ``SHORT_SONG_S`` seconds of the bundled excerpt of the same
#: recording: the player check waits for every play frame to be rendered and the MP4 export
#: renders them all again, so a short song keeps CI's browser step short.
SHARED_SONG = ROOT.parent / "shared" / "data" / "real" / "music" / "Kevin_MacLeod_-_Vibe_Ace.hq.ogg"
SHORT_SONG_S = 15.0
#: The upload cap the test starts the studio with (MB): the song is under it, junk over it.
CAP_MB = 5


def song(scratch: Path) -> Path:
    """The song to upload: the long recording if asked for, else a 15-s cut of the bundled
    excerpt (a real recording, written as Ogg Vorbis as a user's file would be)."""
    if os.environ.get("RDKIT_DANCE_STUDIO_LONG_SONG") and SHARED_SONG.is_file():
        return SHARED_SONG
    import soundfile

    from rdkit_dance.datasets import sample_real_music_path
    y, sr = soundfile.read(str(sample_real_music_path()), dtype="float32")
    out = scratch / "Vibe_Ace_first_15s.ogg"
    soundfile.write(str(out), y[:int(SHORT_SONG_S * sr)], sr, format="OGG", subtype="VORBIS")
    return out


class Studio:
    """``rdkit-dance studio`` as a subprocess; its output goes to a log file."""

    def __init__(self, scratch: Path) -> None:
        self.scratch = scratch
        self.tmp = scratch / "studio-tmp"
        self.tmp.mkdir()
        self.log_path = scratch / "studio.log"
        self.port = free_port()
        env = dict(os.environ, TMPDIR=str(self.tmp), OMP_NUM_THREADS="1",
                   PYTHONUNBUFFERED="1")
        for var in ("MPLBACKEND", "PYVISTA_OFF_SCREEN"):
            env.pop(var, None)
        paths = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + paths)
        self._log = open(self.log_path, "w")
        self.started = time.time()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "rdkit_dance.cli", "studio", "--no-browser",
             "--port", str(self.port), "--max-upload-mb", str(CAP_MB)],
            stdout=self._log, stderr=subprocess.STDOUT, env=env, cwd=scratch)
        self.url = self._wait_url(120)

    def _wait_url(self, timeout: float) -> str:
        end = time.time() + timeout
        while time.time() < end:
            m = re.search(r"rdkit-dance studio: (http://\S+)", self.log())
            if m:
                return m.group(1)
            if self.proc.poll() is not None:
                raise RuntimeError(f"the studio exited: {self.log()[-2000:]}")
            time.sleep(0.2)
        raise RuntimeError(f"no URL from the studio in {timeout} s: {self.log()[-2000:]}")

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self) -> int:
        """Ctrl-C, as a person stops it; the exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


@pytest.fixture(scope="module")
def studio(scratch):
    s = Studio(scratch)
    yield s
    s.stop()


class Page:
    """The studio page in the driver's current tab (waits and clicks)."""

    def __init__(self, driver) -> None:
        from selenium.common.exceptions import StaleElementReferenceException
        from selenium.webdriver.common.by import By
        from selenium.webdriver.support.ui import WebDriverWait

        self.driver, self.By = driver, By
        self._stale = StaleElementReferenceException
        self.Wait = WebDriverWait

    def wait(self, seconds: float):
        return self.Wait(self.driver, seconds, poll_frequency=0.2,
                         ignored_exceptions=[self._stale])

    def find(self, css: str, timeout: float = 60):
        return self.wait(timeout).until(lambda d: (els := d.find_elements(self.By.CSS_SELECTOR,
                                                                          css)) and els[0])

    def text(self, css: str) -> str:
        els = self.driver.find_elements(self.By.CSS_SELECTOR, css)
        return els[0].text if els else ""

    def message(self) -> str:
        return self.text(".rd-studio-message")

    def click(self, css: str, timeout: float = 60) -> None:
        for _ in range(5):  # widgets re-render their children after each action
            try:
                el = self.find(css, timeout)
                self.driver.execute_script("arguments[0].scrollIntoView({block: 'center', "
                                           "inline: 'center'});", el)
                el.click()
                return
            except self._stale:
                time.sleep(0.3)
        raise AssertionError(f"could not click {css}")

    def wait_message(self, pattern: str, timeout: float = 120) -> str:
        self.wait(timeout).until(lambda d: re.search(pattern, self.message()))
        return self.message()

    def upload(self, path: Path) -> None:
        self.find(".rd-upload-input").send_keys(str(path))

    def beats(self) -> list[str]:
        """Per beat of the timeline, its title (``beat i at t s: T..·B..``)."""
        return self.driver.execute_script(
            "return [...document.querySelectorAll('.rd-tl-beat')].map(e => e.title);")

    def classes_of_beat(self, i: int) -> str:
        return self.driver.execute_script(
            "const e = document.querySelector(`.rd-tl-beat[data-beat='${arguments[0]}']`);"
            "return e ? e.className : '';", i)

    def shot(self, name: str) -> None:
        folder = os.environ.get("RDKIT_DANCE_STUDIO_SHOTS")
        if folder:
            Path(folder).mkdir(parents=True, exist_ok=True)
            self.driver.save_screenshot(str(Path(folder) / f"studio-{name}.png"))


def _key(title: str) -> str:
    return title.split(": ")[-1]


def test_studio_upload_edit_play_export_and_bad_input(driver, studio, scratch):
    figures = FIGURES.setdefault("studio", {})
    severe_console_errors(driver)                     # start the console log afresh
    page = Page(driver)
    driver.get(studio.url)
    page.find(".rd-studio .rd-upload-input", 120)
    page.wait_message("upload a song")
    figures["page usable after the command, s"] = round(time.time() - studio.started, 1)
    first = page.find(".rd-studio-session").get_attribute("data-session")

    # A second tab: its own kernel, its own session.
    main = driver.current_window_handle
    driver.switch_to.new_window("tab")
    driver.get(studio.url)
    other = page.find(".rd-studio-session", 120).get_attribute("data-session")
    assert other and other != first
    driver.close()
    driver.switch_to.window(main)

    # A real song through the file input.
    music = song(scratch)
    t = time.time()
    page.upload(music)
    text = page.wait_message(r"\d+ beats", 180)
    figures["upload to timeline, s"] = round(time.time() - t, 1)
    assert music.name in text and "⚠" not in text
    titles = page.wait(60).until(lambda d: page.beats())
    n = len(titles)
    assert n >= 8 and all(re.search(r"T\d+·B\d+", x) for x in titles)
    page.shot("timeline")

    # A beat in the middle: its candidates; pick one that is not its key motion; pin it.
    mid = n // 2
    page.click(f".rd-tl-beat[data-beat='{mid}']")
    page.wait(60).until(lambda d: f"beat {mid} at" in page.text(".rd-studio-beat"))
    page.find(".rd-candidate")
    options = driver.find_elements(page.By.CSS_SELECTOR, ".rd-candidate:not(.rd-candidate-current)")
    assert options, "no other candidate at the middle beat"
    picked = options[0].text.split()[0]
    page.shot("candidates")
    options[0].click()
    page.wait_message(rf"beat {mid}: {re.escape(picked)}")
    assert _key(page.beats()[mid]) == picked
    page.click(".rd-studio-pin")
    page.wait(60).until(lambda d: "rd-tl-pinned" in page.classes_of_beat(mid))

    # Re-walk with another seed: the pinned beat stays, others change.
    before = page.beats()
    seed = page.find(".rd-studio-seed input")
    seed.clear()
    seed.send_keys("7")
    page.click(".rd-studio-re-walk")
    page.wait_message("re-walked")
    page.wait(60).until(lambda d: page.beats() != before)
    after = page.beats()
    assert _key(after[mid]) == picked and "rd-tl-pinned" in page.classes_of_beat(mid)
    assert sum(_key(a) != _key(b) for a, b in zip(before, after)) >= 2

    # Generate, then play: the picture changes and the music plays.
    t = time.time()
    page.click(".rd-studio-generate")
    page.wait_message("press play", 300)
    figures["generate to player, s"] = round(time.time() - t, 1)
    player = lambda: page.find(".rd-studio .rdkit-dance-player", 120)  # noqa: E731
    # The lessons' player checks on the studio's player: a clean picture, scrub latency
    # (<= 100 ms median once pre-rendered), seeking moves the music, play advances the
    # picture with the music as its clock (audio-picture offset <= 50 ms at the 95th
    # percentile); the limits stretch with the machine's load as they do for the lessons.
    check_player(_PlayerView(page), player, figures)
    if os.environ.get("RDKIT_DANCE_STUDIO_SHOTS"):    # the dance playing, for docs/studio.md
        player().find_element(page.By.CSS_SELECTOR, "button.rdp-play").click()
        time.sleep(2.0)
        page.shot("player")
        player().find_element(page.By.CSS_SELECTOR, "button.rdp-play").click()
    # Export BVH: the download parses with an independent reader, one frame per 1/60 s.
    downloads = scratch / "downloads"
    downloads.mkdir(exist_ok=True)
    driver.execute_cdp_cmd("Browser.setDownloadBehavior",
                           {"behavior": "allow", "downloadPath": str(downloads)})
    page.click(".rd-studio-export-bvh")
    bvh_file = page.wait(120).until(lambda d: next(iter(downloads.glob("*.bvh")), None))
    time.sleep(1.0)                                   # let Chromium finish the rename
    from bvh import Bvh
    mocap = Bvh(bvh_file.read_text())
    import soundfile
    duration = soundfile.info(str(music)).duration    # the song's length, read independently
    assert abs(mocap.nframes - round(duration * 60)) <= 1, (mocap.nframes, duration)
    assert abs(mocap.frame_time - 1 / 60) < 1e-6 and len(mocap.get_joints()) >= 20
    figures["BVH frames"] = mocap.nframes

    # Export MP4 (the video with the music): the download is an ISO media file.
    t = time.time()
    page.click(".rd-studio-export-mp4")
    page.wait_message(r"-dance\.mp4: \d+ kB", 600)
    mp4 = page.wait(120).until(lambda d: next(iter(downloads.glob("*.mp4")), None))
    page.wait(60).until(lambda d: mp4.stat().st_size > 0
                        and not list(downloads.glob("*.crdownload")))
    figures["MP4 export to download, s"] = round(time.time() - t, 1)
    head = mp4.read_bytes()[:12]
    assert head[4:8] == b"ftyp", head

    # Bad input: one line in the page each, no traceback; the page keeps working.
    junk = scratch / "not_audio.wav"
    junk.write_bytes(b"this is a text file, not a song\n" * 100)
    page.upload(junk)
    msg = page.wait_message(r"⚠ not_audio\.wav: not audio")
    page.shot("bad-input")
    big = scratch / "too_big.ogg"
    big.write_bytes(os.urandom(1024) * (1024 * (CAP_MB + 1)))
    page.upload(big)
    page.wait_message(rf"⚠ too_big\.ogg: .* over the upload limit of {CAP_MB} MB")
    silent = scratch / "silence.wav"
    with wave.open(str(silent), "wb") as w:
        w.setnchannels(1), w.setsampwidth(2), w.setframerate(22050)
        w.writeframes(b"\0\0" * 22050 * 3)
    page.upload(silent)
    page.wait_message(r"⚠ silence\.wav: ")
    body = driver.find_element(page.By.TAG_NAME, "body").text
    assert "Traceback" not in body and "Error displaying widget" not in body
    assert len(page.beats()) == n                     # the song before is still there
    page.click(".rd-studio-undo")
    page.wait_message("undid re-walk")
    assert "not audio" in msg and "Traceback" not in msg

    assert severe_console_errors(driver) == []
    assert "Traceback" not in studio.log(), studio.log()[-3000:]

    # Voilà serves the page and no file: not its notebook, not the run's settings.
    import urllib.error
    import urllib.request
    base, token = studio.url.split("?")
    for path in ("voila/files/studio.ipynb", "voila/files/../config.json", "studio.ipynb"):
        with pytest.raises(urllib.error.HTTPError) as info:
            urllib.request.urlopen(f"{base}{path}?{token}", timeout=30).read()
        assert info.value.code in (403, 404), (path, info.value.code)

    # Ctrl-C: a clean stop, the run folder removed.
    driver.get("about:blank")
    assert studio.stop() == 0, studio.log()[-2000:]
    assert "stopped" in studio.log()
    assert not list(studio.tmp.glob("rdkit-dance-studio-*"))


class _PlayerView:
    """What test_lessons' ``check_player`` needs of a page: its driver, ``By``, waits and
    scrolling."""

    def __init__(self, page: Page) -> None:
        self.driver, self.By, self.wait = page.driver, page.By, page.wait

    def scroll_to(self, element) -> None:
        self.driver.execute_script("arguments[0].scrollIntoView({block: 'center'});", element)
        time.sleep(0.3)
