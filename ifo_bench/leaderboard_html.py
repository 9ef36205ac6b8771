"""``leaderboard/index.html``: the leaderboard as one self-contained web page.

One table per observation type and demo count (agents × tasks, mean ± std over seeds, the
IQM across tasks with its 95% CI), sortable by any column and filterable by task; under
each, the runs behind it with their provenance (agent version, protocol, commit, date,
machine), which a click on an agent's name opens and filters. The figures are embedded, the
script and styles inline: the file opens from disk with no network.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from ifo_bench.envs.registration import TASKS
from ifo_bench.text import demos_text

if TYPE_CHECKING:
    import selenium.webdriver


#: The figures the page shows, if ``ifo-bench leaderboard`` wrote them.
FIGURES = (
    ("figure3_state.png", "The paper's Figure 3: its four methods against the number of demos"),
    ("scores_state.png", "Every agent on the board, in Figure 3's layout"),
    ("iqm.png", "IQM across tasks with 95% CIs"),
    ("profiles_state.png", "Performance profiles: the fraction of runs above each score (low-dim, 10 demos)"),
    ("profiles_pixels.png", "Performance profiles from pixels (10 demos)"),
    ("improvement.png", "Probability of improvement between the paper's methods (10 demos)"),
    ("learning_curves.png", "Learning curves (quick protocol)"),
)
#: The run table's columns: (CSV column, header).
RUN_COLUMNS = (
    ("agent", "agent"), ("agent_version", "version"), ("task", "task"), ("n_demos", "demos"), ("seed", "seed"),
    ("normalized_score", "score"), ("mean_return", "mean return"), ("env_steps", "env steps"),
    ("wall_time_s", "wall time (s)"), ("protocol", "protocol"), ("uses_expert_actions", "expert actions"),
    ("ifo_bench_version", "ifo-bench"), ("git_commit", "commit"), ("code_sha256", "code"),
    ("settings_sha256", "settings"), ("date", "date"), ("machine", "machine"),
)
NUMERIC = {"n_demos", "seed", "normalized_score", "mean_return", "env_steps", "wall_time_s"}

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; white-space: nowrap; }
th { background: #f0f0f0; cursor: pointer; user-select: none; }
th.sorted-asc::after { content: " \\25B2"; } th.sorted-desc::after { content: " \\25BC"; }
td:first-child, th:first-child { text-align: left; }
.seeds, .ci { color: #777; font-size: 0.85em; }
.runs { width: 100%; }
.runs td, .runs th { font-size: 0.85em; white-space: normal; overflow-wrap: anywhere; }
figure { display: block; margin: 0 0 1.5em; } figure img { max-width: 100%; height: auto; }
.hidden { display: none; }
"""

_SCRIPT = """
function cellValue(row, index) {
  const cell = row.children[index];
  const raw = cell.dataset.value !== undefined ? cell.dataset.value : cell.textContent;
  const number = parseFloat(raw);
  return raw !== "" && !isNaN(number) && isFinite(raw) ? number : raw.toLowerCase();
}
function sortBy(header) {
  const table = header.closest("table");
  const index = Array.from(header.parentNode.children).indexOf(header);
  const ascending = !header.classList.contains("sorted-asc");
  table.querySelectorAll("th").forEach(th => th.classList.remove("sorted-asc", "sorted-desc"));
  header.classList.add(ascending ? "sorted-asc" : "sorted-desc");
  const body = table.tBodies[0];
  const rows = Array.from(body.rows);
  rows.sort((a, b) => {
    const x = cellValue(a, index), y = cellValue(b, index);
    const missingX = x === "-", missingY = y === "-";
    if (missingX || missingY) return missingX - missingY;  // runs missing a task sort last
    return (x < y ? -1 : x > y ? 1 : 0) * (ascending ? 1 : -1);
  });
  rows.forEach(row => body.appendChild(row));
}
function applyFilters() {
  const task = document.getElementById("task-filter").value;
  document.querySelectorAll("[data-task]").forEach(el => {
    el.classList.toggle("hidden", task !== "" && el.dataset.task !== task);
  });
  document.querySelectorAll("table.runs").forEach(table => {
    const agent = table.dataset.agent || "";
    Array.from(table.tBodies[0].rows).forEach(row => {
      const show = (task === "" || row.dataset.rowTask === task) && (agent === "" || row.dataset.agent === agent);
      row.classList.toggle("hidden", !show);
    });
  });
}
function showRuns(link) {
  const section = link.closest("section");
  const details = section.querySelector("details");
  const table = details.querySelector("table.runs");
  table.dataset.agent = link.dataset.agent;
  details.querySelector(".runs-of").textContent = "of " + link.dataset.agent + " ";
  details.open = true;
  applyFilters();
  details.scrollIntoView();
}
function showAllRuns(button) {
  const details = button.closest("details");
  details.querySelector("table.runs").dataset.agent = "";
  details.querySelector(".runs-of").textContent = "";
  applyFilters();
}
document.querySelectorAll("th").forEach(th => th.addEventListener("click", () => sortBy(th)));
document.getElementById("task-filter").addEventListener("change", applyFilters);
document.querySelectorAll("a.show-runs").forEach(a => a.addEventListener("click", event => {
  event.preventDefault(); showRuns(a);
}));
document.querySelectorAll("button.all-runs").forEach(b => b.addEventListener("click", () => showAllRuns(b)));
"""


def _esc(value: object) -> str:
    return html.escape(str(value), quote=True)


def _number(value: float, digits: int) -> str:
    return f"{value:,.{digits}f}" if digits else f"{value:,.0f}"


def _run_cell(column: str, value: Any) -> str:
    if column in NUMERIC and pd.notna(value):
        shown = {"normalized_score": _number(float(value), 3), "mean_return": _number(float(value), 1),
                 "wall_time_s": _number(float(value), 1)}.get(column, _esc(int(value)))
        return f'<td data-value="{_esc(repr(float(value)))}">{shown}</td>'
    if column in ("git_commit", "code_sha256", "settings_sha256"):  # the run's computation (ifo_bench.identity)
        return f'<td data-value="{_esc(value)}" title="{_esc(value)}">{_esc(str(value)[:10])}</td>'
    return f"<td>{_esc('' if pd.isna(value) else value)}</td>"


def _scores_table(group: pd.DataFrame, agg: pd.DataFrame, tasks: list[str]) -> str:
    head = "".join(f'<th data-task="{_esc(t)}">{_esc(t)}</th>' for t in tasks)
    lines = [f"<table class=\"scores\"><thead><tr><th>agent</th>{head}<th>IQM [95% CI]</th></tr></thead><tbody>"]
    iqms = {a["agent"]: a for a in agg.to_dict("records")}
    for agent, rows in group.groupby("agent"):
        by_task = {r["task"]: r for r in rows.to_dict("records")}
        cells = []
        for task in tasks:
            r = by_task.get(task)
            if r is None:
                cells.append(f'<td data-task="{_esc(task)}" data-value="-">-</td>')
                continue
            spread = "(1 seed)" if r["seeds"] == 1 else f"± {r['std']:.2f} ({r['seeds']})"
            cells.append(f'<td data-task="{_esc(task)}" data-value="{_esc(repr(float(r["mean"])))}">'
                         f'{r["mean"]:.2f} <span class="seeds">{spread}</span></td>')
        a = iqms[agent]
        covered = "" if a["tasks"] == len(tasks) else f" ({a['tasks']} of {len(tasks)} tasks)"
        cells.append(f'<td data-value="{_esc(repr(float(a["iqm"])))}">{a["iqm"]:.2f} '
                     f'<span class="ci">[{a["ci_low"]:.2f}, {a["ci_high"]:.2f}]{covered}</span></td>')
        link = f'<a href="#" class="show-runs" data-agent="{_esc(agent)}" title="show its runs">{_esc(agent)}</a>'
        lines.append(f'<tr data-agent="{_esc(agent)}"><td data-value="{_esc(agent)}">{link}</td>{"".join(cells)}</tr>')
    lines.append("</tbody></table>")
    return "\n".join(lines)


def _runs_table(runs: pd.DataFrame) -> str:
    head = "".join(f"<th>{_esc(title)}</th>" for _, title in RUN_COLUMNS)
    lines = ["<details><summary>runs <span class=\"runs-of\"></span>and their provenance</summary>",
             '<button class="all-runs" type="button">all agents</button>',
             f'<table class="runs" data-agent=""><thead><tr>{head}</tr></thead><tbody>']
    for run in runs.sort_values(["agent", "task", "seed"]).to_dict("records"):
        cells = "".join(_run_cell(column, run[column]) for column, _ in RUN_COLUMNS)
        lines.append(f'<tr data-agent="{_esc(run["agent"])}" data-row-task="{_esc(run["task"])}">{cells}</tr>')
    lines.append("</tbody></table></details>")
    return "\n".join(lines)


def _figures(directory: Path) -> str:
    parts = []
    for name, caption in FIGURES:
        path = directory / name
        if path.exists():
            data = base64.b64encode(path.read_bytes()).decode()
            parts.append(f'<figure><img alt="{_esc(caption)}" src="data:image/png;base64,{data}">'
                         f"<figcaption>{_esc(caption)}</figcaption></figure>")
    return "<section><h2>Figures</h2>\n" + "\n".join(parts) + "</section>" if parts else ""


def render_html(frame: pd.DataFrame, stats: pd.DataFrame, agg: pd.DataFrame, figures_dir: Path | None = None) -> str:
    """The page for a leaderboard record.

    Args:
        frame: the record's rows (:func:`~ifo_bench.record.read_record`).
        stats: :func:`~ifo_bench.aggregate.per_task` of ``frame``.
        agg: :func:`~ifo_bench.aggregate.across_tasks` of ``frame``.
        figures_dir: where the plots are, to embed them (``None``: no figures).

    Returns:
        The HTML text, self-contained.
    """
    ok = frame[frame["status"] == "ok"]
    tasks_on_board = [t for t in TASKS if t in set(ok["task"])]
    options = "".join(f'<option value="{_esc(t)}">{_esc(t)}</option>' for t in tasks_on_board)
    sections = []
    for (obs_type, n_demos), group in stats.groupby(["obs_type", "n_demos"]):
        tasks = list(TASKS)  # a task no agent has run yet stays in view (and the IQM says it covers fewer)
        runs = ok[(ok["obs_type"] == obs_type) & (ok["n_demos"] == n_demos)]
        cell_agg = agg[(agg["obs_type"] == obs_type) & (agg["n_demos"] == n_demos)]
        sections.append(
            f'<section data-obs="{_esc(obs_type)}" data-demos="{int(n_demos)}">'
            f"<h2>{_esc(obs_type)}, {demos_text(int(n_demos))}</h2>\n"
            f"{_scores_table(group, cell_agg, tasks)}\n{_runs_table(runs)}</section>"
        )
    summary = f"{len(frame):,} rows: {len(ok):,} finished runs of {ok['agent'].nunique()} agents"
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>ifo-bench leaderboard</title>
<style>{_STYLE}</style>
</head>
<body>
<h1>ifo-bench leaderboard</h1>
<p>Normalized score (random = 0, expert = 1) per task: mean over seeds, with the std and the
number of seeds; across tasks, the interquartile mean with a 95% stratified-bootstrap CI.
Made by <code>ifo-bench leaderboard</code> from <code>leaderboard.csv</code>
(<span id="summary">{_esc(summary)}</span>). Click a column to sort, an agent to
see its runs.</p>
<label>Task: <select id="task-filter"><option value="">all tasks</option>{options}</select></label>
{"".join(sections)}
{_figures(figures_dir) if figures_dir is not None else ""}
<script>{_SCRIPT}</script>
</body>
</html>
"""


def headless_chromium() -> selenium.webdriver.Chrome:
    """A Selenium driver of the system's headless Chromium (for the page's browser test and
    its screenshot in docs/), with the browser's console log kept.

    Raises:
        RuntimeError: selenium, ``chromium`` or ``chromedriver`` missing; the message says
            what to install (``apt-get install chromium chromium-driver``; browsers that
            tools download themselves cannot be used offline).
    """
    import shutil

    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        raise RuntimeError("selenium is not installed: pip install -e '.[test]'") from None
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver_path = shutil.which("chromedriver")
    if not (chromium and driver_path):
        raise RuntimeError("no headless Chromium here: apt-get install chromium chromium-driver")
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for flag in (
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--disable-gpu",
        "--window-size=1400,1000",
    ):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver_path), options=options)
