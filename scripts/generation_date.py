"""``generationDateAndTime`` of a packaged model description: the date of the commit it is built from.

The committed ``modelDescription/*.xml`` is compared byte for byte with the Rust variable tables, so
it cannot carry a date; :func:`stamp` adds one while packaging. The date is ``SOURCE_DATE_EPOCH`` when
set (the reproducible-builds convention), else the HEAD commit's committer date, so that building the
same commit twice gives the same archive contents.
"""

import datetime
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def source_date():
    """The build's date as FMI writes it (xs:dateTime in UTC, e.g. ``2026-12-21T13:25:07Z``)."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is None:
        proc = subprocess.run(
            ["git", "log", "-1", "--format=%ct", "HEAD"], cwd=ROOT, capture_output=True, text=True
        )
        if proc.returncode != 0 or not proc.stdout.strip():
            sys.exit(f"generationDateAndTime: set SOURCE_DATE_EPOCH or build from a git checkout ({proc.stderr.strip()})")
        epoch = proc.stdout.strip()
    when = datetime.datetime.fromtimestamp(int(epoch), datetime.timezone.utc)
    return when.strftime("%Y-%m-%dT%H:%M:%SZ")


def stamp(xml_text):
    """``xml_text`` with ``generationDateAndTime`` after its ``generationTool`` attribute."""
    stamped, n = re.subn(
        r'(\sgenerationTool="[^"]*")', rf'\1 generationDateAndTime="{source_date()}"', xml_text, count=1
    )
    if n != 1 or "generationDateAndTime" in xml_text:
        raise ValueError("the model description must have a generationTool and no generationDateAndTime")
    return stamped
