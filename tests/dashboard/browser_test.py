#!/usr/bin/env python3
"""erpo dashboard in a real browser: Debian's headless Chromium, driven by Selenium, against a
real local cluster (this build's erpo-coordinator on an ephemeral loopback port, two
erpo-workers and `erpo dashboard --listen 127.0.0.1:0`).

What it checks, in one browser and one cluster so the whole run stays well under a minute:
  1. the jobs table lists a job submitted with the CLI;
  2. the job's learning curve gains points while the job runs;
  3. the cancel button cancels it;
  4. the map draws, in every free cell, the arrow of the greedy action of the policy that
     `erpo policy get` fetches;
  5. the .npy download is the same bytes as `erpo policy get --format npy`;
  6. a job submitted from the form runs to the end;
  7. a bad parameter shows the coordinator's own message;
  8. the cluster view counts the two workers and their two slots;
  9. the HTTP guard: foreign Host, cross-site or unlabelled POST, non-JSON body, and a token
     the coordinator does not take for a client (a worker's) are each refused with a message.
A screenshot of each view goes to $ERPO_DASHBOARD_TEST_OUT (default ./dashboard-test-output).

Binaries: $ERPO_COORDINATOR_BINARY, $ERPO_WORKER_BINARY, $ERPO_CLI_BINARY (ctest sets them,
tests/dashboard/CMakeLists.txt). Exit 77 (ctest: skipped) where Chromium, ChromeDriver or
Selenium is missing.
"""

import faulthandler
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

SKIP = 77
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
# FrozenLake's actions (left, down, right, up) as the SVG's arrow shapes.
FROZENLAKE_ARROWS = {0: "#arrow-w", 1: "#arrow-s", 2: "#arrow-e", 3: "#arrow-n"}


def skip(reason: str) -> None:
    print(f"dashboard_browser_test skipped: {reason}", file=sys.stderr)
    sys.exit(SKIP)


for program in (CHROMIUM, CHROMEDRIVER):
    if not os.access(program, os.X_OK):
        skip(f"{program} is missing (Debian: apt-get install chromium chromium-driver)")
try:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select, WebDriverWait
except ImportError as missing:
    skip(f"{missing} (Debian: apt-get install python3-selenium)")

# The test says where the coordinator is; the caller's settings must not leak in.
for variable in ("ERPO_COORDINATOR", "ERPO_TOKEN_FILE", "ERPO_TLS_CA", "ERPO_TLS_CERT", "ERPO_TLS_KEY"):
    os.environ.pop(variable, None)

REPO = Path(__file__).resolve().parents[2]
BUILD = Path(os.environ.get("ERPO_BUILD_DIR") or REPO / "build")
COORDINATOR = os.environ.get("ERPO_COORDINATOR_BINARY") or str(BUILD / "server/erpo-coordinator")
WORKER = os.environ.get("ERPO_WORKER_BINARY") or str(BUILD / "worker/erpo-worker")
CLI = os.environ.get("ERPO_CLI_BINARY") or str(BUILD / "client/erpo")
OUT = Path(os.environ.get("ERPO_DASHBOARD_TEST_OUT") or "dashboard-test-output").resolve()


class Processes:
    """The children this test starts, stopped (SIGTERM, then SIGKILL after 5 s) latest first."""

    def __init__(self, directory: Path):
        self.directory = directory
        self.children = []

    def start(self, name: str, argv) -> subprocess.Popen:
        stdout = open(self.directory / f"{name}.out", "wb")
        stderr = open(self.directory / f"{name}.log", "wb")
        child = subprocess.Popen([str(a) for a in argv], stdin=subprocess.DEVNULL, stdout=stdout, stderr=stderr)
        self.children.append(child)
        return child

    def first_line(self, name: str, child: subprocess.Popen, prefix: str) -> str:
        """What follows `prefix` on the first line of the child's stdout."""
        deadline = time.monotonic() + 15
        out = self.directory / f"{name}.out"
        while time.monotonic() < deadline and child.poll() is None:
            lines = out.read_text(errors="replace").splitlines()
            if lines and lines[0].startswith(prefix):
                return lines[0][len(prefix):].strip()
            time.sleep(0.02)
        raise AssertionError(f"{name} did not start:\n" + (self.directory / f"{name}.log").read_text(errors="replace"))

    def stop(self) -> None:
        for child in reversed(self.children):
            if child.poll() is None:
                child.terminate()
        for child in reversed(self.children):
            try:
                child.wait(timeout=5)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()


def cli(address: str, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run([CLI, "--coordinator", address, *args], capture_output=True, text=True, timeout=60)
    if check and result.returncode != 0:
        raise AssertionError(f"erpo {' '.join(args)} exited {result.returncode}: {result.stderr}")
    return result


def http(url: str, method: str = "GET", body: bytes = None, headers: dict = None):
    """(status, parsed JSON body) of one request, errors included."""
    request = urllib.request.Request(url, data=body, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(request, timeout=10) as response:
            return response.status, json.loads(response.read() or b"null")
    except urllib.error.HTTPError as error:
        return error.code, json.loads(error.read() or b"null")


def start_dashboard(processes: Processes, name: str, coordinator: str, *global_flags: str) -> str:
    child = processes.start(name, [CLI, "--coordinator", coordinator, *global_flags, "dashboard",
                                   "--listen", "127.0.0.1:0", "--poll-interval", "0.5"])
    return processes.first_line(name, child, "erpo dashboard listening on ").rstrip("/")


def open_browser(downloads: Path, profile: Path):
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 f"--user-data-dir={profile}", "--window-size=1400,1100"):
        options.add_argument(flag)
    options.add_experimental_option("prefs", {"download.default_directory": str(downloads),
                                              "download.prompt_for_download": False})
    browser = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    browser.set_page_load_timeout(20)
    browser.set_script_timeout(20)
    return browser


def wait_for(browser, condition, timeout: float, what: str):
    try:
        return WebDriverWait(browser, timeout, poll_frequency=0.05).until(lambda _: condition())
    except Exception as error:  # selenium's TimeoutException, or a stale element
        raise AssertionError(f"timed out after {timeout} s waiting for {what}") from error


def text(browser, element_id: str) -> str:
    return browser.find_element(By.ID, element_id).text


def screenshot(browser, name: str) -> None:
    browser.save_screenshot(str(OUT / f"{name}.png"))


def greedy_actions(policy_json: str):
    rows = json.loads(policy_json)["probabilities"]
    return [max(range(len(row)), key=lambda a: (row[a], -a)) for row in rows]


def main() -> int:
    # Where a run that hangs is stuck, before ctest's timeout kills it without a word.
    faulthandler.dump_traceback_later(90, exit=True)
    started = time.monotonic()
    OUT.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="erpo-dashboard-test-"))
    processes = Processes(work)
    browser = None
    try:
        coordinator = processes.start("coordinator", [COORDINATOR, "--listen", "127.0.0.1:0",
                                                      "--state-dir", work / "state"])
        address = processes.first_line("coordinator", coordinator, "erpo-coordinator listening on ")
        for i in (1, 2):
            processes.start(f"worker-{i}", [WORKER, "--coordinator", address, "--threads", "1", "--name", f"w{i}"])
        dashboard = start_dashboard(processes, "dashboard", address)
        browser = open_browser(work / "downloads", work / "profile")
        print(f"cluster, dashboard and browser up in {time.monotonic() - started:.1f} s")

        # 1. A job submitted with the CLI appears in the jobs table. Large batches and a high
        # cap keep it running until the test cancels it.
        job = cli(address, "submit", "--env", "frozenlake/level3", "--base", "frozenlake/base",
                  "--set", "batch_size=200", "--set", "max_iterations=100000").stdout.strip()
        browser.get(dashboard + "/#/jobs")
        row = f'#jobs-body tr[data-job-id="{job}"]'
        wait_for(browser, lambda: browser.find_elements(By.CSS_SELECTOR, row), 10, f"{job} in the jobs table")
        wait_for(browser, lambda: browser.find_element(By.CSS_SELECTOR, row).get_attribute("data-state") == "running",
                 10, f"{job} running in the table")
        assert "frozenlake/level3" in browser.find_element(By.CSS_SELECTOR, row).text
        wait_for(browser, lambda: "2 workers" in text(browser, "coordinator-status"), 10, "the status line")
        screenshot(browser, "jobs")

        # 2. Its learning curve gains points while it runs.
        browser.find_element(By.CSS_SELECTOR, row).click()
        curve_points = lambda: int(browser.execute_script(
            "const s = document.getElementById('curve-svg'); return s ? Number(s.dataset.points) : 0;"))
        wait_for(browser, lambda: curve_points() > 0, 10, "the first points of the curve")
        first = curve_points()
        wait_for(browser, lambda: curve_points() > first + 10, 10, "the curve to gain points")
        assert text(browser, "job-state") == "running", text(browser, "job-state")
        wait_for(browser, lambda: browser.find_elements(By.CSS_SELECTOR, "#map svg"), 10, "the map")
        print(f"curve grew from {first} to {curve_points()} points while running")

        # 3. The cancel button cancels it; its policy stays, fixed from then on.
        browser.find_element(By.ID, "job-cancel").click()
        wait_for(browser, lambda: text(browser, "job-state") == "cancelled", 10, "the job cancelled")
        cancelled = json.loads(cli(address, "status", job, "--output", "json").stdout)
        assert cancelled["state"] == "cancelled", cancelled

        # 4. The map shows, in every free cell, the arrow of the fetched policy's greedy action.
        policy = greedy_actions(cli(address, "policy", "get", job, "--format", "json").stdout)
        side = math.isqrt(len(policy))
        assert side * side == len(policy), "frozenlake/level3 is a square map"
        browser.refresh()  # the map of the final policy; the curve replayed whole
        wait_for(browser, lambda: browser.find_elements(By.CSS_SELECTOR, "#map svg use.arrow"), 10, "map arrows")
        wait_for(browser, lambda: curve_points() == cancelled["iteration"], 10,
                 f"the replayed curve's {cancelled['iteration']} points")
        arrows = browser.execute_script("""
            const svg = document.querySelector('#map svg');
            const cell = svg.querySelector('rect.floor').width.baseVal.value / arguments[0];
            return [...svg.querySelectorAll('use.arrow')].map((u) => [
              Math.floor(u.x.baseVal.value / cell), Math.floor(u.y.baseVal.value / cell),
              u.getAttribute('xlink:href') || u.getAttribute('href')]);""", side)
        assert len(arrows) >= side * side // 2, f"only {len(arrows)} arrows on a {side} x {side} map"
        for col, row_index, href in arrows:
            expected = FROZENLAKE_ARROWS[policy[row_index * side + col]]
            assert href == expected, f"cell (row {row_index}, col {col}): {href}, greedy action says {expected}"
        print(f"map: {len(arrows)} arrows agree with the greedy actions of erpo policy get")
        screenshot(browser, "job")

        # 5. The .npy download is erpo policy get's bytes.
        cli(address, "policy", "get", job, "--format", "npy", "-o", str(work / "cli.npy"))
        browser.find_element(By.ID, "download-npy").click()
        downloaded = work / "downloads" / f"{job}-train.npy"
        wait_for(browser, downloaded.exists, 10, f"the download {downloaded.name}")
        time.sleep(0.1)  # the file appears under its name once complete, but be sure
        assert downloaded.read_bytes() == (work / "cli.npy").read_bytes(), "the download differs from erpo policy get"

        # 6. A job submitted from the form runs.
        browser.get(dashboard + "/#/submit")
        wait_for(browser, lambda: browser.find_elements(By.CSS_SELECTOR, '#env-catalogue option[value="frozenlake/level1"]'),
                 10, "the catalogue in the form")
        Select(browser.find_element(By.ID, "env-catalogue")).select_by_value("frozenlake/level1")
        assert Select(browser.find_element(By.ID, "base-catalogue")).first_selected_option.get_attribute("value") \
            == "frozenlake/base", "the level's own base is preselected"
        seed = browser.find_element(By.ID, "seed")
        seed.clear()
        seed.send_keys("2")
        browser.find_element(By.ID, "overrides").send_keys("max_iterations=40")
        browser.find_element(By.ID, "submit-button").click()
        wait_for(browser, lambda: browser.current_url.split("#")[-1].startswith("/job/job-"), 15, "the new job's view")
        submitted = browser.current_url.split("/job/")[-1]
        wait_for(browser, lambda: text(browser, "job-state") == "done", 20, f"{submitted} done")
        status = json.loads(cli(address, "status", submitted, "--output", "json").stdout)
        assert status["state"] == "done" and status["iteration"] == 40, status
        params = browser.find_element(By.ID, "job-params").text
        assert "max_iterations 40" in params and "seed 2" in params, params

        # 7. A bad parameter shows the coordinator's message, the same as the CLI gets.
        refused = cli(address, "submit", "--env", "frozenlake/level1", "--base", "frozenlake/base",
                      "--set", "alpha=-3", check=False)
        assert refused.returncode == 2, refused
        message = refused.stderr.strip().removeprefix("erpo submit: ")
        browser.get(dashboard + "/#/submit")
        wait_for(browser, lambda: browser.find_elements(By.CSS_SELECTOR, '#env-catalogue option'), 10, "the form")
        overrides = browser.find_element(By.ID, "overrides")
        overrides.clear()
        overrides.send_keys("alpha=-3")
        browser.find_element(By.ID, "submit-button").click()
        wait_for(browser, lambda: browser.find_element(By.ID, "submit-error").is_displayed(), 10, "the error")
        assert message in text(browser, "submit-error"), (message, text(browser, "submit-error"))
        screenshot(browser, "submit-error")

        # 8. The cluster view.
        browser.get(dashboard + "/#/cluster")
        wait_for(browser, lambda: "workers connected 2" in text(browser, "cluster-table"), 10, "2 workers")
        wait_for(browser, lambda: "slots (leases sampled at once) 2" in text(browser, "cluster-table"), 10,
                 "their 2 slots")
        screenshot(browser, "cluster")

        # 9. What the guard refuses, each with a message saying what is allowed.
        port = dashboard.rsplit(":", 1)[1]
        status, body = http(dashboard + "/api/jobs", headers={"Host": f"attacker.example:{port}"})
        assert status == 403 and "not this dashboard's" in body["error"], (status, body)
        submission = json.dumps({"env": {"catalogue": "frozenlake/level1"}, "base": {"catalogue": "frozenlake/base"}}).encode()
        json_type = {"Content-Type": "application/json"}
        status, body = http(dashboard + "/api/jobs", "POST", submission, json_type)
        assert status == 403 and "own page" in body["error"], (status, body)
        status, body = http(dashboard + "/api/jobs", "POST", submission, {**json_type, "Origin": "http://attacker.example"})
        assert status == 403 and "cross-site" in body["error"], (status, body)
        status, body = http(dashboard + "/api/jobs", "POST", submission,
                            {"Content-Type": "text/plain", "Origin": dashboard})
        assert status == 400 and "application/json" in body["error"], (status, body)
        status, body = http(dashboard + f"/api/jobs/{job}/cancel", "GET")
        assert status == 404, (status, body)  # no GET changes anything

        # A coordinator that wants tokens, and a dashboard holding the worker's: refused clearly.
        (work / "client.token").write_text("client-secret\n")
        (work / "worker.token").write_text("worker-secret\n")
        secured = processes.start("secured", [COORDINATOR, "--listen", "127.0.0.1:0", "--state-dir", work / "secured",
                                              "--client-token-file", work / "client.token",
                                              "--worker-token-file", work / "worker.token"])
        secured_address = processes.first_line("secured", secured, "erpo-coordinator listening on ")
        wrong = start_dashboard(processes, "dashboard-wrong-token", secured_address,
                                "--token-file", str(work / "worker.token"))
        status, body = http(wrong + "/api/jobs", "POST", submission, {**json_type, "Origin": wrong})
        assert status == 403 and "refused the dashboard's token" in body["error"], (status, body)
        print(f"refused with the worker's token: {body['error']}")

        elapsed = time.monotonic() - started
        print(f"dashboard_browser_test passed in {elapsed:.1f} s; screenshots in {OUT}")
        return 0
    except Exception:
        if browser is not None:
            screenshot(browser, "failure")
            print(f"the page at the failure: {OUT / 'failure.png'}", file=sys.stderr)
        raise
    finally:
        if browser is not None:
            browser.quit()
        processes.stop()
        if os.environ.get("ERPO_DASHBOARD_TEST_KEEP"):
            print(f"kept {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
