"""Files beside a worksheet (images, a PDF, a data table) that its texts reference by a relative path.

``![Cascata](cascata.png)`` in a worksheet's text is served at ``/worksheet/cascata.png``: the page
``/worksheet/<id>`` resolves the relative path against ``/worksheet/``. Only the extensions of
:data:`ASSET_TYPES` are assets; a worksheet's source (``.md``, ``.toml``) never is, nor a hidden file,
nor a path that leaves the labs folder (``..``, an absolute path, a symbolic link pointing out of it).
"""

from __future__ import annotations

import re
from pathlib import Path

from maglev.labs.messages import is_portuguese, say

#: extension -> the content type it is served with (an SVG also gets :data:`SVG_CSP`)
ASSET_TYPES = {
    ".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".gif": "image/gif",
    ".webp": "image/webp", ".svg": "image/svg+xml", ".pdf": "application/pdf",
    ".csv": "text/csv; charset=utf-8", ".txt": "text/plain; charset=utf-8",
}

#: an SVG opened on its own is a document: no script runs in it, nothing is fetched but images of the site
SVG_CSP = ("default-src 'none'; img-src 'self' data:; style-src 'unsafe-inline'; sandbox; "
           "frame-ancestors 'self'")


def asset_file(folder: str | Path, rel: str) -> Path | None:
    """The file ``rel`` (a relative path with '/') of the labs ``folder`` if it is an asset, else None."""
    if not rel or len(rel) > 300 or "\\" in rel or "\0" in rel or rel.startswith("/"):
        return None
    parts = rel.split("/")
    if any(p in ("", ".", "..") or p.startswith(".") for p in parts):
        return None
    if Path(parts[-1]).suffix.lower() not in ASSET_TYPES:
        return None
    root = Path(folder).resolve()
    try:
        real = (root / rel).resolve(strict=True)
    except (OSError, RuntimeError):
        return None
    if not real.is_relative_to(root) or not real.is_file() or real.suffix.lower() not in ASSET_TYPES:
        return None  # out of the folder, or a link named x.png to a worksheet's source
    return real


_IMG_RE = re.compile(r"!\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+[\"'][^)]*[\"'])?\s*\)")
_LINK_RE = re.compile(r"(?<!!)\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+[\"'][^)]*[\"'])?\s*\)")


def referenced_files(text: str) -> list[tuple[str, bool]]:
    """Relative paths a Markdown text references: (path, is an image) for ``![..](x)`` and ``[..](x)``;
    web addresses, absolute paths and anchors are not files of the folder."""
    out = []
    for rx, img in ((_IMG_RE, True), (_LINK_RE, False)):
        for m in rx.finditer(text or ""):
            target = m.group(1).split("#")[0].split("?")[0]
            if not target or re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith(("/", "#")):
                continue
            if not img and Path(target).suffix.lower() not in ASSET_TYPES:
                continue  # a link to a page of the site, say ../lab/pabst-pid
            out.append((target, img))
    return out


def asset_problems(parsed, folder: str | Path) -> list[str]:
    """A worksheet's references to files that would not load: missing, not an asset type, or out of the folder."""
    pt = is_portuguese(parsed.header)
    texts: list[tuple[int, str]] = [(line, parsed.sections.get(key, "")) for key, line in parsed.section_lines.items()]
    texts += [(parsed.line_of(loc), text) for loc, text in parsed.header_texts() if "](" in text]
    out = []
    for line, text in texts:
        for target, img in referenced_files(text):
            what_en, what_pt = ("image", "imagem") if img else ("file", "arquivo")
            if Path(target).suffix.lower() not in ASSET_TYPES:
                kinds = ", ".join(sorted(ASSET_TYPES))
                out.append(f"{parsed.path}:{line}: " + say(
                    f"the {what_en} '{target}' would not be served: a file beside a worksheet is one of {kinds}",
                    f"o {what_pt} '{target}' não seria servido: um arquivo ao lado do roteiro é {kinds}", pt))
            elif asset_file(folder, target) is None:
                out.append(f"{parsed.path}:{line}: " + say(
                    f"the {what_en} '{target}' is not in the worksheet's folder ({folder}): check the name"
                    " (capitals count) or copy the file there",
                    f"{'a' if img else 'o'} {what_pt} '{target}' não está na pasta do roteiro ({folder}): confira o"
                    " nome (maiúsculas contam) ou copie o arquivo para lá", pt))
    return list(dict.fromkeys(out))
