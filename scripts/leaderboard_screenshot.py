"""A screenshot of ``leaderboard/index.html`` in headless Chromium, for docs/.

    ifo-bench leaderboard && python scripts/leaderboard_screenshot.py   # -> docs/images/leaderboard.png

Needs ``apt-get install chromium chromium-driver`` and selenium (the ``test`` extra).
"""

from pathlib import Path

from ifo_bench.leaderboard_html import headless_chromium

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    driver = headless_chromium()
    try:
        driver.get((ROOT / "leaderboard" / "index.html").as_uri())
        out = ROOT / "docs" / "images" / "leaderboard.png"
        driver.save_screenshot(str(out))
        print(f"wrote {out}")
    finally:
        driver.quit()


if __name__ == "__main__":
    main()
