"""The leaderboard's HTML results page, loaded in a real headless browser.

Debian's ``chromium`` and ``chromium-driver`` driven by selenium (in the dev extra); ``.ci/run``
installs both. The page is made from a small physics-free run (three controllers and one that
cannot be imported), then loaded from ``file://``: every controller has its row, every column
sorts, the figures decode, and the browser console shows no error.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import pytest

from haptic_gym.leaderboard.report import write_reports
from haptic_gym.leaderboard.runner import run_leaderboard

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
FAKE = "haptic_gym.leaderboard.testing:fake_episode"
RANKED = ["tdpa", "prioritized-box", "none"]
BROKEN = "no_such_module.x:Y"

#: Flags that work in this container (no GPU, no sandbox, nothing fetched in the background).
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage"]  # fmt: skip


@pytest.fixture(scope="module")
def page(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("page")
    suite = {"suite": "suite-page", "version": 0,
             "entries": [{"scenario": s, "device": d, "duration_s": 0.3, "seeds": [0, 1]}
                         for s, d in [("approach-hold", "equal"), ("tap", "weak-j2")]]}  # fmt: skip
    path = tmp / "suite-page.json"
    path.write_text(json.dumps(suite))
    res = run_leaderboard([*RANKED, BROKEN], str(path), out=tmp, jobs=0, episode_fn=FAKE,
                          progress=False, field=RANKED)  # fmt: skip
    paths = write_reports(res.scores(), tmp, res.entry_errors, {"episodes run": res.n_run})
    return paths["html"]


@pytest.fixture(scope="module")
def browser():
    if not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()):
        pytest.skip(
            f"needs Debian's chromium and chromium-driver ({CHROMIUM}, {CHROMEDRIVER}): "
            "apt-get install -y chromium chromium-driver (.ci/run does)"
        )
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium (dev extra) missing")
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="haptic-gym-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for f in [*FLAGS, f"--user-data-dir={profile}"]:
        opts.add_argument(f)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(options=opts, service=Service(executable_path=CHROMEDRIVER))
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def _rows(driver) -> list[str]:
    return driver.execute_script(
        "return Array.from(document.querySelectorAll('#ranking tbody tr'))"
        ".map(r => r.getAttribute('data-controller'));"
    )


def _column(driver, i: int) -> list[str]:
    return driver.execute_script(
        "return Array.from(document.querySelectorAll('#ranking tbody tr'))"
        f".map(r => r.cells[{i}].getAttribute('data-sort'));"
    )


def _click(driver, header: str) -> None:
    from selenium.webdriver.common.by import By

    ths = driver.find_elements(By.CSS_SELECTOR, "#ranking thead th")
    next(th for th in ths if th.text.strip(" ▲▼") == header).click()


def test_page_shows_every_controller_sorts_and_logs_no_error(page, browser):
    from selenium.webdriver.common.by import By

    browser.get(page.as_uri())
    assert browser.title == "Leaderboard: suite-page"
    caption = browser.find_element(By.CSS_SELECTOR, "#ranking caption").text
    assert caption.startswith("Ranking: controllers that pass the safety gate in every cell")
    ranked = _rows(browser)
    assert set(ranked) == {*RANKED, BROKEN} and ranked[-1] == BROKEN  # not run: listed last
    broken = browser.find_element(By.CSS_SELECTOR, f'#ranking tr[data-controller="{BROKEN}"]')
    assert "not run" in broken.text
    # the probability-of-improvement matrix has a row per ranked controller
    assert len(browser.find_elements(By.CSS_SELECTOR, "#poi tbody tr")) == len(RANKED)
    # every embedded figure decodes
    n_ok = browser.execute_script(
        "return Array.from(document.images).filter(i => i.complete && i.naturalWidth > 0).length;"
    )
    assert n_ok == len(browser.find_elements(By.TAG_NAME, "img")) == 5
    # sorting: by name, reversed, by score (numbers ascending, rows without one last), by rank
    _click(browser, "controller")
    assert _rows(browser) == sorted(ranked)
    _click(browser, "controller")
    assert _rows(browser) == sorted(ranked, reverse=True)
    heads = [th.text.strip(" ▲▼") for th in browser.find_elements(By.CSS_SELECTOR, "#ranking th")]
    i_score = heads.index("score IQM (0-1)")
    _click(browser, "score IQM (0-1)")
    keys = _column(browser, i_score)
    nums = [float(k) for k in keys if k]
    assert nums == sorted(nums) and keys[-1] == "" and len(nums) == len(RANKED)
    _click(browser, "rank")
    assert _rows(browser) == ranked
    # the console: a probe error shows it is captured, then nothing else is an error
    browser.execute_script("console.error('probe-from-test')")
    logs = browser.get_log("browser")
    assert any("probe-from-test" in e["message"] for e in logs)
    errors = [e for e in logs if e["level"] == "SEVERE" and "probe-from-test" not in e["message"]]
    assert errors == []
