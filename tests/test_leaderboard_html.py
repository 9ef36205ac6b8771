"""``leaderboard/index.html``: self-contained, and in a real headless browser it loads
without errors, sorts, filters, opens a row's provenance and shows the record's numbers."""

import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

from ifo_bench.aggregate import across_tasks, per_task
from ifo_bench.leaderboard_html import headless_chromium, render_html
from ifo_bench.record import RECORD_IN_CHECKOUT, read_record

RECORD = Path(__file__).resolve().parents[1] / RECORD_IN_CHECKOUT


@pytest.fixture(scope="module")
def board():
    frame = read_record(RECORD)
    return frame, per_task(frame), across_tasks(frame, reps=200)


@pytest.fixture(scope="module")
def page(board, tmp_path_factory):
    frame, stats, agg = board
    path = tmp_path_factory.mktemp("html") / "index.html"
    path.write_text(render_html(frame, stats, agg, RECORD.parent))
    return path


class _Collector(HTMLParser):
    def __init__(self):
        super().__init__()
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.links += [v for k, v in attrs if k in ("src", "href") and v]


def test_the_page_needs_no_network(page):
    collector = _Collector()
    collector.feed(page.read_text())
    remote = [link for link in collector.links if re.match(r"(https?:)?//", link)]
    assert not remote, f"the page loads {remote} from the network"
    assert any(link.startswith("data:image/png;base64,") for link in collector.links), "figures are embedded"


def test_hostile_agent_text_is_escaped():
    frame = read_record(RECORD)
    frame = frame[frame["status"] == "ok"].head(3).copy()
    frame["machine"] = "<script>alert(1)</script>"
    text = render_html(frame, per_task(frame), across_tasks(frame, reps=50))
    assert "<script>alert(1)" not in text and "&lt;script&gt;alert(1)" in text


# ---------------------------------------------------------------- in a real browser
def _browser():
    try:
        return headless_chromium()
    except RuntimeError as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def browser(page):
    driver = _browser()
    driver.get(page.as_uri())
    yield driver
    driver.quit()


def _section(browser, obs_type="state", n_demos=10):
    from selenium.webdriver.common.by import By

    return browser.find_element(By.CSS_SELECTOR, f'section[data-obs="{obs_type}"][data-demos="{n_demos}"]')


def test_loads_without_console_errors(browser):
    errors = [entry for entry in browser.get_log("browser") if entry["level"] == "SEVERE"]
    assert not errors, errors
    assert browser.title == "ifo-bench leaderboard"


def test_the_numbers_shown_are_the_records(browser, board):
    from selenium.webdriver.common.by import By

    frame, stats, _ = board
    ok = frame[frame["status"] == "ok"]
    shown = browser.execute_script(
        "return Array.from(document.querySelectorAll('table.runs tbody tr')).map(r => "
        "[r.closest('section').dataset.obs, r.dataset.agent, r.dataset.rowTask, r.children[3].textContent, "
        "r.children[4].textContent, r.children[5].dataset.value, r.children[5].textContent])"
    )
    assert len(shown) == len(ok)
    record = {(r["obs_type"], r["agent"], r["task"], int(r["n_demos"]), int(r["seed"])): r["normalized_score"]
              for r in ok.to_dict("records")}  # a task's state and pixel runs share agent, demos and seed
    for obs_type, agent, task, n_demos, seed, exact, text in shown:
        score = record[(obs_type, agent, task, int(n_demos), int(seed))]
        assert float(exact) == score and text == f"{score:,.3f}"
    # the per-task means in the score tables are those of per_task.csv
    section = _section(browser)
    for row in section.find_elements(By.CSS_SELECTOR, "table.scores tbody tr"):
        agent = row.get_attribute("data-agent")
        for cell in row.find_elements(By.CSS_SELECTOR, "td[data-task]"):
            if cell.get_attribute("data-value") == "-":
                continue
            mean = stats.query("agent == @agent and obs_type == 'state' and n_demos == 10 and "
                               "task == @cell.get_attribute('data-task')")["mean"].item()
            assert cell.text.startswith(f"{mean:.2f}")


def _column(browser, table, index):
    return browser.execute_script(
        "return Array.from(arguments[0].tBodies[0].rows).map(r => r.children[arguments[1]].dataset.value)",
        table, index)


def test_clicking_a_header_sorts_the_rows(browser):
    from selenium.webdriver.common.by import By

    table = _section(browser).find_element(By.CSS_SELECTOR, "table.scores")
    headers = table.find_elements(By.TAG_NAME, "th")
    iqm = len(headers) - 1
    headers[iqm].click()
    ascending = [float(v) for v in _column(browser, table, iqm)]
    assert ascending == sorted(ascending)
    headers[iqm].click()
    descending = [float(v) for v in _column(browser, table, iqm)]
    assert descending == sorted(ascending, reverse=True) and descending != ascending
    headers[0].click()
    names = _column(browser, table, 0)
    assert names == sorted(names, key=str.lower)


def test_filtering_by_task_hides_the_other_tasks(browser):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    Select(browser.find_element(By.ID, "task-filter")).select_by_value("Hopper")
    section = _section(browser)
    visible = [
        th.text for th in section.find_elements(By.CSS_SELECTOR, "table.scores th[data-task]") if th.is_displayed()
    ]
    assert visible == ["Hopper"]
    tasks = browser.execute_script(
        "return Array.from(document.querySelectorAll('table.runs tbody tr:not(.hidden)')).map(r => r.dataset.rowTask)")
    assert tasks and set(tasks) == {"Hopper"}
    Select(browser.find_element(By.ID, "task-filter")).select_by_value("")


def test_an_agents_provenance_is_one_click_away(browser, board):
    from selenium.webdriver.common.by import By

    frame = board[0]
    section = _section(browser)
    section.find_element(By.CSS_SELECTOR, 'a.show-runs[data-agent="gaifo"]').click()
    details = section.find_element(By.TAG_NAME, "details")
    assert details.get_attribute("open") is not None
    rows = [r for r in details.find_elements(By.CSS_SELECTOR, "table.runs tbody tr") if r.is_displayed()]
    expected = frame.query("status == 'ok' and agent == 'gaifo' and obs_type == 'state' and n_demos == 10")
    assert len(rows) == len(expected)
    from ifo_bench.leaderboard_html import RUN_COLUMNS

    column = {name: i for i, (name, _) in enumerate(RUN_COLUMNS)}
    cells = [r.find_elements(By.TAG_NAME, "td") for r in rows]
    assert {c[column["git_commit"]].get_attribute("data-value") for c in cells} == set(expected["git_commit"])
    assert ({c[column["code_sha256"]].get_attribute("data-value") for c in cells}
            == set(expected["code_sha256"].astype(str))), "each run names its computation"
    assert all(c[column["machine"]].text for c in cells), "each run names its machine"


def test_screenshot_of_the_page(browser, tmp_path):
    """Not an assertion on pixels: the page renders to a non-empty image (docs/ keeps one)."""
    path = tmp_path / "leaderboard.png"
    assert browser.save_screenshot(str(path)) and path.stat().st_size > 10_000


def test_the_provenance_table_fits_the_window_and_the_figures_are_shown_readably(browser):
    """The runs table ran off the right edge (15 unwrapped columns, machine names of 40
    characters), and the figures were 640-pixel thumbnails of 16-inch-wide plots."""
    from selenium.webdriver.common.by import By

    section = _section(browser)
    section.find_element(By.CSS_SELECTOR, 'a.show-runs[data-agent="gaifo"]').click()
    viewport = browser.execute_script("return document.documentElement.clientWidth")
    table = section.find_element(By.CSS_SELECTOR, "table.runs")
    assert table.is_displayed() and table.rect["x"] + table.rect["width"] <= viewport, (table.rect, viewport)
    scroll_width = browser.execute_script("return document.documentElement.scrollWidth")
    assert scroll_width <= viewport, "the page scrolls sideways"
    images = browser.find_elements(By.CSS_SELECTOR, "figure img")
    assert images, "the record's figures are embedded"
    for image in images:
        natural = browser.execute_script("return arguments[0].naturalWidth", image)
        shown = image.rect["width"]
        assert shown >= min(natural, 0.9 * (viewport - 2 * 32)) - 1, (image.get_attribute("alt"), shown, natural)
