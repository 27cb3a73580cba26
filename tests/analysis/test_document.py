"""lsevo.analysis.document: the two writers against hand-written Markdown and HTML, escaping
included, the figure blocks, number formatting and the report folder."""

import json
import math

import pytest

from lsevo.analysis.document import (
    STYLE,
    Code,
    Heading,
    Image,
    Items,
    Plot,
    Table,
    Text,
    drawn,
    figure_file,
    markdown,
    number,
    page,
    plot_blocks,
    write_report,
)

SMALL = [
    Heading("A report", 1),
    Text("Two learners."),
    Items(("first", "second")),
    Heading("Numbers"),
    Table(("learner", "MBF"), (("BO", "4.11 ± 0.73"), ("NIPES", "n/a"))),
    Image("figures/curves.png", "Learning curves"),
    Heading("Detail", 3),
]

SMALL_MARKDOWN = """# A report

Two learners.

- first
- second

## Numbers

| learner | MBF |
| --- | --- |
| BO | 4.11 ± 0.73 |
| NIPES | n/a |

![Learning curves](figures/curves.png)

*Learning curves*

### Detail
"""

SMALL_BODY = (
    "<h1>A report</h1>\n"
    "<p>Two learners.</p>\n"
    "<ul><li>first</li><li>second</li></ul>\n"
    "<h2>Numbers</h2>\n"
    "<table><thead><tr><th>learner</th><th>MBF</th></tr></thead><tbody>"
    "<tr><td>BO</td><td>4.11 ± 0.73</td></tr><tr><td>NIPES</td><td>n/a</td></tr>"
    "</tbody></table>\n"
    '<figure><img src="figures/curves.png" alt="Learning curves">'
    "<figcaption>Learning curves</figcaption></figure>\n"
    "<h3>Detail</h3>"
)

# Markup characters in every kind of block: HTML escapes them, Markdown keeps them (but for the
# pipe in a table cell, which would split the row).
AWKWARD = [
    Heading("<b> & 'c'"),
    Text('a < b & "c"'),
    Items(("x > y",)),
    Table(("a|b", "body"), (("<i>", Code("core{front: B(90)} & <x>")), ("1 | 2", Code("a|b")))),
    Image('figures/"odd" & <name>.png', "it's <big>"),
]

AWKWARD_MARKDOWN = """## <b> & 'c'

a < b & "c"

- x > y

| a\\|b | body |
| --- | --- |
| <i> | `core{front: B(90)} & <x>` |
| 1 \\| 2 | `a\\|b` |

![it's <big>](figures/"odd" & <name>.png)

*it's <big>*
"""

AWKWARD_BODY = (
    "<h2>&lt;b&gt; &amp; &#x27;c&#x27;</h2>\n"
    "<p>a &lt; b &amp; &quot;c&quot;</p>\n"
    "<ul><li>x &gt; y</li></ul>\n"
    "<table><thead><tr><th>a|b</th><th>body</th></tr></thead><tbody>"
    "<tr><td>&lt;i&gt;</td><td><code>core{front: B(90)} &amp; &lt;x&gt;</code></td></tr>"
    "<tr><td>1 | 2</td><td><code>a|b</code></td></tr>"
    "</tbody></table>\n"
    '<figure><img src="figures/&quot;odd&quot; &amp; &lt;name&gt;.png" alt="it&#x27;s &lt;big&gt;">'
    "<figcaption>it&#x27;s &lt;big&gt;</figcaption></figure>"
)


def html_page(title: str, body: str) -> str:
    """The page `page` should write around `body`, spelt out."""
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head><meta charset="utf-8">'
        f"<title>{title}</title><style>{STYLE}</style></head>\n"
        f"<body>\n{body}\n</body>\n</html>\n"
    )


def test_markdown_of_a_small_document():
    assert markdown(SMALL) == SMALL_MARKDOWN


def test_html_of_a_small_document():
    assert page(SMALL, "A report") == html_page("A report", SMALL_BODY)


def test_markdown_escapes_only_pipes_in_table_cells():
    assert markdown(AWKWARD) == AWKWARD_MARKDOWN


def test_html_escapes_text_attributes_and_the_title():
    assert page(AWKWARD, "R&D <1>") == html_page("R&amp;D &lt;1&gt;", AWKWARD_BODY)


def test_an_empty_document():
    assert markdown([]) == "\n"
    assert page([], "t") == html_page("t", "")


@pytest.mark.parametrize("render", [markdown, lambda blocks: page(blocks, "t")])
def test_something_else_is_not_a_block(render):
    with pytest.raises(TypeError, match="not a report block: 'text'"):
        render([Text("fine"), "text"])


@pytest.mark.parametrize(
    ("value", "digits", "text"),
    [(4.114, 2, "4.11"), (0.0005, 3, "0.001"), (-1.25, 1, "-1.2"), (3, 0, "3"), (7.0, 3, "7.000")],
)
def test_number_rounds_to_its_digits(value, digits, text):
    assert number(value, digits) == text == f"{value:.{digits}f}"


@pytest.mark.parametrize("value", [None, math.nan, math.inf, -math.inf])
def test_a_missing_number_is_named(value):
    assert number(value, 2) == "n/a"
    assert number(value, 2, "–") == "–"


def test_figure_blocks():
    assert figure_file("fitness") == "figures/fitness.png"
    assert plot_blocks(Plot("Curves", "figures/c.png")) == [Image("figures/c.png", "Curves")]
    assert plot_blocks(Plot("Curves", "figures/c.png", "one run")) == [
        Image("figures/c.png", "Curves (one run)")
    ]
    assert plot_blocks(Plot("Curves", note="not drawn: no run")) == [
        Text("Curves: not drawn: no run.")
    ]
    figures = {"a": Plot("A", "figures/a.png"), "b": Plot("B", note="no"), "c": Plot("C", "c.png")}
    assert drawn(figures) == {"a": "figures/a.png", "c": "c.png"}


def test_write_report(tmp_path):
    out = tmp_path / "report"
    figures = {"curves": Plot("Curves", "figures/curves.png"), "other": Plot("O", note="no")}
    summary = {"mbf": 4.11, "missing": None, "name": "ü"}
    written = write_report(out, "A report", SMALL, summary, figures)
    assert written == [
        out / "report.md",
        out / "index.html",
        out / "summary.json",
        out / "figures" / "curves.png",  # drawn by the caller; listed, not written
    ]
    assert (out / "report.md").read_text(encoding="utf-8") == SMALL_MARKDOWN
    assert (out / "index.html").read_text(encoding="utf-8") == html_page("A report", SMALL_BODY)
    assert (out / "summary.json").read_text() == json.dumps(summary, indent=1) + "\n"
    assert sorted(path.name for path in out.iterdir()) == [
        "index.html",
        "report.md",
        "summary.json",
    ]


def test_write_report_refuses_nan_in_the_summary(tmp_path):
    with pytest.raises(ValueError, match="Out of range float"):
        write_report(tmp_path, "t", SMALL, {"mbf": math.nan}, {})
    assert not list(tmp_path.iterdir())  # no text without its numbers, no temporary files
