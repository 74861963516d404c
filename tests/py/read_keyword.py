"""Read an LS-DYNA keyword file with a third-party reader, ansys-dyna-core's keyword
deck (PyPI `ansys-dyna-core`, `ansys.dyna.core.lib.deck.Deck`), and print what it parsed
as JSON: every field of *MAT_PLASTICITY_COMPRESSION_TENSION (MAT_124) and every
*DEFINE_CURVE with its points. tests/lsdyna.rs compares them with the file jamdem wrote.

Usage: python3 tests/py/read_keyword.py FILE.k

Exit 2 when the reader is missing (scripts/test.sh installs it); exit 1 when a keyword of
the file stays unparsed (the deck keeps such a keyword as a plain string).
"""

import json
import math
import sys

try:
    from ansys.dyna.core.lib.deck import Deck
except ImportError as e:  # pragma: no cover - the Rust test reports this
    print(f"ansys-dyna-core is missing ({e}): run `bash scripts/test.sh`", file=sys.stderr)
    sys.exit(2)

MAT_FIELDS = [
    "mid", "ro", "e", "pr", "c", "p", "fail", "tdel",
    "lcidc", "lcidt", "lcsrc", "lcsrt", "srflag", "lcfail", "ec", "rpct",
    "pc", "pt", "pcutc", "pcutt", "pcutf", "srfilt",
    "k",
]
CURVE_FIELDS = ["lcid", "sidr", "sfa", "sfo", "offa", "offo", "dattyp", "lcint"]


def plain(v):
    """A JSON value: numpy scalars as Python numbers, NaN (a blank field) as null."""
    if v is None:
        return None
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and math.isnan(v):
        return None
    return v


def main(path):
    deck = Deck()
    deck.import_file(path)
    out = {"keywords": [], "unparsed": [], "mat": [], "curves": []}
    for kw in deck.all_keywords:
        if isinstance(kw, str):
            out["unparsed"].append(kw.splitlines()[0] if kw else "")
            continue
        name = type(kw).__name__
        out["keywords"].append(name)
        if name in ("MatPlasticityCompressionTension", "Mat124"):
            m = {f: plain(getattr(kw, f)) for f in MAT_FIELDS}
            m["viscoelastic_rows"] = int(len(kw.constants))
            out["mat"].append(m)
        elif name == "DefineCurve":
            c = {f: plain(getattr(kw, f)) for f in CURVE_FIELDS}
            c["title"] = kw.title
            c["points"] = [[plain(a), plain(o)] for a, o in kw.curves[["a1", "o1"]].values.tolist()]
            out["curves"].append(c)
    json.dump(out, sys.stdout, indent=1)
    print()
    if out["unparsed"]:
        print(f"unparsed keywords: {out['unparsed']}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
