"""Remake the README's screenshot of ``jpseg view``: the example room's labels in the browser.

    python examples/previews/make_view_png.py

Runs the README's first command (``jpseg predict examples/scene1000_00``) in a temporary folder,
then ``jpseg view jpseg-out`` there, opens the URL it prints in headless Chromium (Debian's
``chromium``, software WebGL) at 1280 x 800, closes the browser's software-rendering notice and
writes the page as ``view.png`` next to this script.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parents[1] / "tests"))
from chromium import Browser  # noqa: E402  (the tests' driver of headless Chromium)


def main() -> None:
    example = HERE.parent / "scene1000_00"
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "jpseg", "predict", str(example), "-q"], cwd=tmp, check=True)
        view = subprocess.Popen(
            [sys.executable, "-m", "jpseg", "view", "jpseg-out"],
            cwd=tmp,
            stdout=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        try:
            line = view.stdout.readline()
            print(line, end="")
            url = re.search(r"http://\S+", line).group(0)
            with Browser(1280, 800) as browser:
                browser.open(url)
                browser.settled()
                browser.evaluate("document.querySelector('.mantine-Notification-closeButton')?.click()")
                shot = browser.settled()
        finally:
            view.send_signal(signal.SIGINT)
            view.wait(60)
    out = HERE / "view.png"
    Image.fromarray(np.ascontiguousarray(shot)).save(out, optimize=True)  # (256 colours lose the swatches)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
