"""The README's parameter table, generated from the nodes' declarations (``python -m gaze_nav.tools.param_table``).

The README holds this table between ``<!-- parameters:begin -->`` and ``<!-- parameters:end -->``; a test
checks that it is what the nodes declare, so the documented interface cannot drift from the code.
"""

from __future__ import annotations

from gaze_nav.executables import NODE_EXECUTABLES
from gaze_nav.ros.params import node_parameters

BEGIN, END = "<!-- parameters:begin -->", "<!-- parameters:end -->"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render() -> str:
    """The Markdown table of every node's declared parameters: default, range or choices, description."""
    lines = ["| node | parameter | default | range / choices | description |", "|---|---|---|---|---|"]
    for node in NODE_EXECUTABLES:
        for spec in node_parameters(node):
            if spec.choices:
                valid = " \\| ".join(spec.choices)
            elif spec.minimum is not None or spec.maximum is not None:
                low = "-∞" if spec.minimum is None else spec.minimum
                high = "∞" if spec.maximum is None else spec.maximum
                valid = f"[{low}, {high}]"
            else:
                valid = ""
            default = str(spec.default).lower() if isinstance(spec.default, bool) else spec.default
            read_only = " (read-only)" if spec.read_only else ""
            lines.append(f"| `{node}` | `{spec.name}` | `{default}` | {valid} | {_cell(spec.description)}{read_only} |")
    return "\n".join(lines)


def main() -> int:
    """Print the table."""
    print(render())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
