"""MkDocs hook: copy the README's "## Results" section into the benchmark page.

The page ``benchmarks.md`` holds the line ``{{ README_RESULTS }}``; at build time it is
replaced by the README's section, so the numbers in the docs are the README's, always.
"""

from __future__ import annotations

from pathlib import Path

PLACEHOLDER = "{{ README_RESULTS }}"


def readme_results(readme: Path) -> str:
    """The text of the README's ``## Results`` section, without its heading."""
    lines = readme.read_text().splitlines()
    try:
        start = lines.index("## Results") + 1
    except ValueError as err:
        raise ValueError(f"{readme} has no '## Results' section") from err
    end = next((k for k in range(start, len(lines)) if lines[k].startswith("## ")), len(lines))
    # README links are relative to the repository root, docs pages to docs/.
    return "\n".join(lines[start:end]).replace("](docs/", "](").strip() + "\n"


def on_page_markdown(markdown: str, page, config, files) -> str:  # noqa: ARG001
    """Substitute the placeholder on the page that has it."""
    if PLACEHOLDER not in markdown:
        return markdown
    readme = Path(config["config_file_path"]).parent / "README.md"
    return markdown.replace(PLACEHOLDER, readme_results(readme))
