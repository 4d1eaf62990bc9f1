"""The web console in a real headless Chromium (Debian's chromium + chromedriver, Selenium).

Load the page, refuse a wrong token, take the lease, switch modes, drive with the keyboard and
see the robot move, trigger and reset an E-stop, and save a screenshot.
"""

import os
import shutil
import time

import numpy as np
import pytest

from pronghorn.console import ConsoleClient
from pronghorn.console.web import WebConsole
from robot_process import free_port, start_robot

CHROMIUM, DRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"


@pytest.fixture
def browser():
    if not (os.path.exists(CHROMIUM) and os.path.exists(DRIVER)):
        if os.environ.get("CI"):
            pytest.fail("CI must install chromium and chromium-driver (.ci/run)")
        pytest.skip("Debian's chromium and chromium-driver are not installed")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in (
        "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--window-size=1280,900",
    ):  # fmt: skip
        opts.add_argument(flag)
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    yield driver
    driver.quit()


def _wait_text(driver, element_id, predicate, timeout=8.0):
    from selenium.webdriver.common.by import By

    end = time.time() + timeout
    text = ""
    while time.time() < end:
        text = driver.find_element(By.ID, element_id).text
        if predicate(text):
            return text
        time.sleep(0.05)
    raise AssertionError(f"#{element_id} is '{text}'")


def test_the_console_page_drives_the_robot(robot_process, browser, tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    client = ConsoleClient("web-op", connect=[robot_process])
    web = WebConsole(client, token="s3cret-token", port=0)
    web.start()
    try:
        browser.get(web.url.replace("s3cret-token", "wrong-token"))
        assert "bad or missing token" in browser.page_source
        assert web.rejected >= 1
        browser.get(web.url)
        _wait_text(browser, "conn", lambda t: t == "connected")
        # the robot's camera feeds (rendered offscreen in its own thread) and the thermal maximum
        end = time.time() + 10.0
        both = "return ['cam-rgb', 'cam-thermal'].every(id => document.getElementById(id).naturalWidth > 0)"
        while time.time() < end and not browser.execute_script(both):
            time.sleep(0.1)
        assert browser.execute_script("return document.getElementById('cam-rgb').naturalWidth") == 320
        assert (
            15.0 < float(_wait_text(browser, "thermal-max", lambda t: t != "—")) < 45.0
        )  # no hot parts here
        # the 3D view: the world's geometry (flat ground: nothing but the floor, which is left out) and
        # the robot's skeleton from its joint states and odometry (4 legs of 4 points)
        assert client.scene() == []
        skeleton = web.status()["skeleton"]
        assert skeleton is not None and all(len(chain) == 4 for chain in skeleton["legs"].values())
        feet_z = [chain[-1][2] for chain in skeleton["legs"].values()]
        assert max(abs(z - 0.03) for z in feet_z) < 0.02  # the foot spheres' centres rest on the ground
        browser.find_element(By.ID, "acquire").click()
        _wait_text(browser, "holder", lambda t: t == "web-op")
        # haptic teleoperation: the robot goes on three legs; drag the foot widget, feel the force
        browser.find_element(By.CSS_SELECTOR, '.mode[data-mode="teleop"]').click()
        _wait_text(browser, "mode", lambda t: t == "teleop")
        _wait_text(browser, "teleop", lambda t: t == "manipulate", timeout=10.0)
        browser.find_element(By.ID, "engage").click()
        pad = browser.find_element(By.ID, "foot")
        ActionChains(browser).move_to_element(pad).click_and_hold().move_by_offset(40, -30).pause(
            1.5
        ).perform()
        ActionChains(browser).release().perform()
        _wait_text(browser, "force", lambda t: t not in ("—", "0.0, 0.0, 0.0"))
        browser.save_screenshot(str(tmp_path / "console_teleop.png"))
        browser.find_element(By.ID, "engage").click()
        browser.find_element(By.CSS_SELECTOR, '.mode[data-mode="semi"]').click()
        _wait_text(browser, "mode", lambda t: t == "semi")
        _wait_text(browser, "teleop", lambda t: t == "stand", timeout=12.0)
        browser.find_element(By.CSS_SELECTOR, '.gait[data-gait="trot"]').click()
        # the robot's status names the gait a velocity command walks with: the button lights up
        selected = "return document.querySelector('.gait.on')?.dataset.gait || ''"
        end = time.time() + 5.0
        while time.time() < end and browser.execute_script(selected) != "trot":
            time.sleep(0.05)
        assert browser.execute_script(selected) == "trot", web.status()["warnings"]
        speed = browser.find_element(By.ID, "speed")
        browser.execute_script("arguments[0].value = 0.3; arguments[0].oninput()", speed)
        body = browser.find_element(By.TAG_NAME, "body")
        ActionChains(browser).move_to_element(body).key_down("w").perform()
        # the trot starts at the next all-feet-down instant once commanded (later in wall time on a
        # slow host: in CI the 3 s from the key press covered 0.197 m): the window starts with it
        try:
            _wait_text(browser, "gait-now", lambda t: t == "trot", timeout=10.0)
        except AssertionError as err:  # a trot the friction estimate refused says why in the status
            s = web.status()
            raise AssertionError(f"{err}; μ estimate {s['mu_estimate']}, warnings {s['warnings']}") from None
        x0 = float(_wait_text(browser, "pos", lambda t: "," in t).split(",")[0])
        time.sleep(3.0)
        ActionChains(browser).key_up("w").perform()
        x1 = float(_wait_text(browser, "pos", lambda t: "," in t).split(",")[0])
        assert x1 - x0 > 0.3, (x0, x1)
        browser.save_screenshot(str(tmp_path / "console.png"))
        browser.find_element(By.ID, "estop0").click()
        _wait_text(browser, "estop-state", lambda t: t == "cat0")
        _wait_text(browser, "safety", lambda t: t == "torque_off")
        browser.find_element(By.ID, "reset").click()
        _wait_text(browser, "estop-state", lambda t: t == "none")
        browser.save_screenshot(str(tmp_path / "console_after_reset.png"))
        if os.environ.get("PRONGHORN_SCREENSHOT"):
            shutil.copy(tmp_path / "console.png", os.environ["PRONGHORN_SCREENSHOT"])
            shutil.copy(tmp_path / "console_teleop.png", os.environ["PRONGHORN_SCREENSHOT"] + ".teleop.png")
    finally:
        web.stop()
        client.close()


FAKE_PAD = """
window.pad = {id: "test pad (standard)", connected: true, mapping: "standard", axes: [0, 0, 0, 0],
              buttons: Array.from({length: 17}, () => ({pressed: false, touched: false, value: 0}))};
Object.defineProperty(navigator, "getGamepads", {value: () => [window.pad], configurable: true});
"""


def test_the_gamepad_drives_only_with_its_deadman_and_the_page_shows_stale_within_1_s_of_a_kill(browser):
    from selenium.webdriver.common.by import By

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = start_robot("--listen", endpoint, "--duration", "60", "--no-cameras")
    client = ConsoleClient("pad-op", connect=[endpoint])
    web = WebConsole(client, token="s3cret-token", port=0)
    web.start()
    try:
        browser.get(web.url)
        _wait_text(browser, "conn", lambda t: t == "connected")
        assert web.streams == 1  # the page is on the pushed events, not polling
        browser.execute_script(FAKE_PAD)
        browser.find_element(By.ID, "acquire").click()
        _wait_text(browser, "holder", lambda t: t == "pad-op")
        browser.find_element(By.CSS_SELECTOR, '.gait[data-gait="trot"]').click()
        speed = browser.find_element(By.ID, "speed")
        browser.execute_script("arguments[0].value = 0.3; arguments[0].oninput()", speed)
        pos = lambda: np.array([float(x) for x in _wait_text(browser, "pos", lambda t: "," in t).split(",")])  # noqa: E731
        # the stick pushed fully forward, the deadman (LB) not held: nothing is sent, nothing moves
        browser.execute_script("window.pad.axes[1] = -1")
        accepted0 = client.status()["accepted"]
        p0 = pos()
        time.sleep(2.0)
        assert "hold LB" in browser.find_element(By.ID, "gamepad").text
        assert np.linalg.norm(pos()[:2] - p0[:2]) < 0.02
        assert client.status()["accepted"] - accepted0 < 25  # keepalives only (5 Hz), no velocity (10 Hz)
        # held: it trots forward; released: it stops
        browser.execute_script("window.pad.buttons[4].pressed = true")
        _wait_text(browser, "gait-now", lambda t: t == "trot", timeout=10.0)
        p1 = pos()
        time.sleep(2.0)
        browser.execute_script("window.pad.buttons[4].pressed = false")
        p2 = pos()
        assert p2[0] - p1[0] > 0.2, (p1, p2)
        # the red button: a category-1 E-stop, without the deadman
        browser.execute_script("window.pad.buttons[1].pressed = true")
        _wait_text(browser, "estop-state", lambda t: t == "cat1")
        # the robot process is killed: the page shows "stale" within 1 s, on every live panel
        proc.kill()
        t_kill = time.time()
        _wait_text(browser, "conn", lambda t: t.startswith("stale"), timeout=3.0)
        elapsed = time.time() - t_kill
        stale = (
            "return [...document.querySelectorAll('section.live')].every(e => e.classList.contains('stale'))"
        )
        assert browser.execute_script(stale)
        print(f"stale shown {elapsed * 1e3:.0f} ms after the robot process was killed")
        assert elapsed <= 1.0, elapsed
    finally:
        web.stop()
        client.close()
        proc.kill()
        proc.wait(timeout=10)
