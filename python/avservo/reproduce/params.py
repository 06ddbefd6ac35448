"""The parameter table of the reproduction report: every config field with its value and its source
(the preset, the paper, and the ambiguity notes it cites)."""
from __future__ import annotations

import re
from typing import Any

from avservo.output.numbers import g
from avservo.output.params import flatten, same, value_text
from avservo.reproduce.report import cite_items


def parameter_rows(cfg: Any, base_name: str, prov_base: dict[str, Any], prov_paper: dict[str, Any], base_cfg: Any,
                   paper_cfg: Any) -> list[list[str]]:
    """One row per config value: value used, the paper's value, source and note."""
    used = flatten(cfg.model_dump(mode="json"))
    base = flatten(base_cfg.model_dump(mode="json"))
    paper = flatten(paper_cfg.model_dump(mode="json"))
    rows = []
    for k, v in used.items():
        if k.split(".")[0] in ("compensation", "adaptation", "start") and k in base and same(v, base[k]):
            continue  # the real-camera variant (docs/real-camera.md), off: not part of the reproduction
        src, note = prov_base.get(k, ("-", ""))
        if k not in base or not same(v, base[k]):
            src, note = "user", f"preset {base_name!r} has {value_text(base.get(k))}"
        psrc, pnote = prov_paper.get(k, ("", ""))
        printed = re.match(r"paper: ([^,;(]+?)\s*[,;(]", pnote) if psrc == "choice" else None
        pv = (value_text(paper[k]) if (k in paper and psrc == "paper") else
              printed.group(1) if printed else "not given")  # a "choice" note "paper: X, ..." names the printed X
        rows.append([f"`{k}`", value_text(v), pv, src, cite_items(note)])
    return rows
