"""Tests of lsevo.robots.body: the notation, validation, walks, grid layout and the JSON forms."""

import json
import typing

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lsevo.robots import body as body_module
from lsevo.robots.body import (
    FACES,
    BodyError,
    Module,
    format,
    from_dict,
    hinge_paths,
    layout,
    load,
    parse,
    read,
    save,
    to_dict,
    validate,
    walk,
)

# The 22 bodies (the paper's suite, ant and park) as revolve2-standards 1.2.4 builds them,
# copied by hand (tests/interop/test_revolve2.py checks the suite against revolve2 itself):
# name -> (notation, modules, hinges, bricks).
ROBOTS = {
    "babya": (
        "core{right: H[H(90)[B(-90){front: H[B]}]], back: H(90)[B(-90){front: H(90)[B(-90)"
        "{left: H[B], right: H[B]}]}], left: H[B]}",
        16,
        8,
        7,
    ),
    "babyb": (
        "core{front: H(90)[B(-90){front: H[B{front: H(90)[B]}]}], right: H(90)[B(-90){front: "
        "H[B{front: H(90)[B]}]}], back: H(90)[B(-90)], left: H(90)[B(-90){front: H[B{front: "
        "H(90)[B]}]}]}",
        21,
        10,
        10,
    ),
    "blokky": (
        "core{back: B{front: H(90)[H(-90)[B{front: B{right: B{front: B, left: B}}, right: "
        "B{front: B{front: H, right: B}}}]], right: H(90)}, left: H(90)}",
        15,
        5,
        9,
    ),
    "garrix": (
        "core{front: H(90), left: H(90)[H[H(-90)[B{front: B, left: H[B{front: H(90), left: "
        "H[H(90)[H(-90)[B]]], right: H(90)}]}]]]}",
        15,
        10,
        4,
    ),
    "gecko": (
        "core{right: H[B], back: H(90)[B(-90){front: H(90)[B(-90){left: H[B], right: H[B]}]}],"
        " left: H[B]}",
        13,
        6,
        6,
    ),
    "insect": (
        "core{right: H(90)[H(-90)[B{front: H(90), left: H(90)[B(-90){front: H(90), right: "
        "H[H[H(90)]]}], right: H}]]}",
        12,
        9,
        2,
    ),
    "linkin": (
        "core{right: H(90)[H[H[H(-90)[B{front: B, left: H[H], right: H(90)[H(-90)[H[H(90)"
        "[H]]]]}]]]], back: H}",
        15,
        12,
        2,
    ),
    "longleg": (
        "core{left: H(90)[H[H[H(-90)[H[B{front: H, left: H(90)[H(-90)[B{left: H(90)[H], "
        "right: H(90)}]], right: H}]]]]]}",
        15,
        12,
        2,
    ),
    "penguin": (
        "core{right: B{left: H(90)[H(-90)[B{left: H(90)[H(-90)[H(90)[B(-90){front: H(90)"
        "[B(-90)], right: H[H[H(90)[B(-90){left: H(90), right: B{front: H(90)}}]]]}]]], "
        "right: H}]]}}",
        19,
        12,
        6,
    ),
    "pentapod": (
        "core{right: H(90)[H[H[H(-90)[B{front: H(90)[B(-90){front: H(90)[B(-90){left: H, "
        "right: H}], left: B, right: H}], left: H}]]]]}",
        15,
        10,
        4,
    ),
    "queen": (
        "core{right: H(90)[H[H(-90)[B{left: H, right: B{front: B{left: H, right: H}, right: "
        "B{front: H(90)[H]}}}]]], back: H(90)}",
        14,
        9,
        4,
    ),
    "salamander": (
        "core{right: H, back: H(90)[B(-90){front: B{front: H(90)[B(-90){front: B{front: "
        "B{front: B{front: H(90)[B(-90){front: H(90), left: B}]}, left: H}, left: H}, left: "
        "H[B{front: H(90)[H(-90)], left: B}]}], left: H}, left: H}], left: H(90)[H(-90)]}",
        25,
        14,
        10,
    ),
    "squarish": (
        "core{back: H[B{front: H, left: H(90)[B(-90){left: B{front: H, left: H(90), right: "
        "H(90)[B(-90){left: B{left: B}}]}}]}]}",
        13,
        6,
        6,
    ),
    "snake": (
        "core{left: H[B{front: H(90)[B(-90){front: H[B{front: H(90)[B(-90){front: H[B{front: "
        "H(90)[B(-90){front: H[B{front: H(90)}]}]}]}]}]}]}]}",
        16,
        8,
        7,
    ),
    "spider": (
        "core{front: H(90)[B(-90){front: H[B]}], right: H(90)[B(-90){front: H[B]}], back: "
        "H(90)[B(-90){front: H[B]}], left: H(90)[B(-90){front: H[B]}]}",
        17,
        8,
        8,
    ),
    "stingray": (
        "core{right: H(90)[H(-90)[B{front: B{front: H(90), left: H[B{front: H[B], right: "
        "H(90)}], right: H(90)}, left: H, right: B}]], back: H(90)}",
        15,
        9,
        5,
    ),
    "tinlicker": (
        "core{right: H(90)[H[H[H(-90)[B{left: B{front: H(90), right: B{front: H[B{front: "
        "H(90), right: B{right: H(90)}}], left: B}}}]]]]}",
        15,
        8,
        6,
    ),
    "turtle": (
        "core{left: B{left: H(90)[H(-90)[B{front: B, left: H(90), right: H[B{front: B, left: "
        "H(90)[H(-90)], right: H[B{left: H(90)[H(-90)[H[H]]], right: H}]}]}]], right: H}}",
        20,
        13,
        6,
    ),
    "ww": (
        "core{right: H(90)[H[H(-90)[B{left: H[B{front: B{right: H(90)[B(-90){left: H(90)"
        "[H[H(-90)]]}]}, left: H}]}]]], back: H}",
        15,
        10,
        4,
    ),
    "zappa": (
        "core{right: H(90)[H[H[H(-90)[H[B{front: H[H], left: H(90)[B(-90){front: H, left: "
        "H[B]}]}]]]]], back: H}",
        15,
        11,
        3,
    ),
    "ant": (
        "core{right: H[B], back: H(90)[B(-90){front: H(90)[B(-90){left: H[B], right: H[B]}], "
        "left: H[B], right: H[B]}], left: H[B]}",
        17,
        8,
        8,
    ),
    "park": (
        "core{back: H(90)[H(-90)[B{front: B{front: H(-90), left: H[B{front: H[B], left: B, "
        "right: H(-90)}], right: H(-90)}, left: H, right: B}]]}",
        15,
        8,
        6,
    ),
}


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_suite_s_bodies_round_trip_with_their_counts(name):
    text, modules, hinges, bricks = ROBOTS[name]
    body = parse(text)
    assert format(body) == text
    kinds = [module.kind for _, module in walk(body)]
    assert (len(kinds), kinds.count("hinge"), kinds.count("brick")) == (modules, hinges, bricks)
    assert len(hinge_paths(body)) == hinges
    assert len(set(layout(body).values())) == modules


def test_parse_tree_shape_and_lenient_whitespace():
    body = parse("  core {\n left :H( -90 ) [ B ] ,front:B{ right: H } }  ")
    assert body == Module(
        "core",
        children=(
            ("left", Module("hinge", -90, (("front", Module("brick")),))),
            ("front", Module("brick", children=(("right", Module("hinge")),))),
        ),
    )
    assert format(body) == "core{left: H(-90)[B], front: B{right: H}}"


def test_lone_core():
    assert parse("core{}") == Module("core")
    assert format(Module("core")) == "core{}"


def test_rotation_kept_as_written():
    body = parse("core{front: H(-270)[B(360)]}")
    assert [m.rotation for _, m in walk(body)] == [0, -270, 360]
    assert format(body) == "core{front: H(-270)[B(360)]}"


# --- validation errors: (text, message part, path, column) --------------------------------

PARSE_ERRORS = [
    ("", "empty input", "core", 1),
    ("   ", "empty input", "core", 1),
    ("core{front: X}", "unknown module 'X'", "core.front", 13),
    ("hinge{front: B}", "unknown module 'hinge'", "core", 1),
    ("core{top: B}", "unknown face 'top'", "core.top", 6),
    ("core{front: B, front: H}", "face 'front' used twice", "core.front", 16),
    ("core{right: B{back: H}}", "a brick has no face 'back'", "core.right.back", 15),
    (
        "core{front: B{left: B{left: B{left: B}}}}",
        "shares cell (0, 0) with core",
        "core.front.left.left.left",
        31,
    ),
    (
        "core{front: B{left: B{front: B}}, left: H(180)[B{left: B}]}",
        "shares cell (1, 2) with core.front.left.front",
        "core.left.front.left",
        50,
    ),
    ("core{front: H(90)[B{left: H}]}", "not planar", "core.front.front.left", 21),
    ("core{front: H[B]", "unbalanced brackets: expected '}'", "core", 17),
    ("core{front: H[B}}", "unbalanced brackets: expected ']'", "core.front", 16),
    ("core{front: H(90[B]}", "'(' is never closed", "core.front", 14),
    ("core{front: H(90, left: H(90)}", "'(' is never closed", "core.front", 14),
    ("core{front: B{left: H}", "unbalanced brackets: expected '}'", "core", 23),
    ("core{front: B}}", "unbalanced brackets: nothing to close", "core", 15),
    ("core{front: B} B", "trailing text after the body", "core", 16),
    ("core(90){front: B}", "the core takes no rotation", "core", 1),
    ("core{front: H(4.5)}", "rotation '4.5' is not an integer", "core.front", 15),
    ("core{front: H(x)}", "rotation 'x' is not an integer", "core.front", 15),
    ("core{front: B(45)}", "rotation 45 is not a multiple of 90", "core.front", 6),
    ("core{front: H{front: B}}", "a hinge's children go in []", "core.front", 14),
    ("core{front: B[H]}", "a brick's children go in {}", "core.front", 14),
    ("core[front: B]", "a core's children go in {}", "core", 5),
    ("core", "expected '{' after core", "core", 5),
    ("core{front B}", "expected ':'", "core.front", 12),
    ("core{front: B{}}", "expected a face name", "core.front", 15),
    ("core{front: H[]}", "expected a module", "core.front.front", 15),
    ("core{front: H[core{}]}", "rooted at the core, and only there", "core.front.front", 15),
]


@pytest.mark.parametrize(("text", "message", "path", "column"), PARSE_ERRORS)
def test_parse_errors_name_the_place(text, message, path, column):
    with pytest.raises(BodyError) as info:
        parse(text)
    error = info.value
    assert message in error.message
    assert ".".join(("core", *error.path)) == path
    assert error.column == column
    shown = str(error)
    assert f"(at {path}, column {column}):" in shown
    assert shown.endswith(f"\n    {text}\n" + " " * (column + 3) + "^")


TREE_ERRORS = [
    (Module("brick"), "rooted at the core", ()),
    (Module("core", 90), "the core takes no rotation", ()),
    (Module("core", children=(("front", Module("wheel")),)), "unknown module kind", ("front",)),
    (Module("core", children=(("front", Module("hinge", 1.0)),)), "not an integer", ("front",)),
    (Module("core", children=(("front", Module("hinge", True)),)), "not an integer", ("front",)),
    (
        Module("core", children=(("front", Module("hinge", 0, (("left", Module("brick")),))),)),
        "a hinge has no face 'left'",
        ("front", "left"),
    ),
    (Module("core", children=(("up", Module("brick")),)), "unknown face 'up'", ("up",)),
]


@pytest.mark.parametrize(("body", "message", "path"), TREE_ERRORS)
def test_validate_errors_name_the_path(body, message, path):
    with pytest.raises(BodyError, match=message) as info:
        validate(body)
    assert info.value.path == path and info.value.column is None


# --- walk, hinge order, layout ------------------------------------------------------------


def test_walk_and_hinge_order():
    body = parse("core{left: H[B{front: H}], front: H(90), right: B{right: H, left: H}}")
    assert [path for path, _ in walk(body)] == [
        (),
        ("left",),
        ("left", "front"),
        ("left", "front", "front"),
        ("front",),
        ("right",),
        ("right", "right"),
        ("right", "left"),
    ]
    assert hinge_paths(body) == [
        ("left",),
        ("left", "front", "front"),
        ("front",),
        ("right", "right"),
        ("right", "left"),
    ]


def test_layout_spider():
    cells = layout(parse(ROBOTS["spider"][0]))
    limb = [(), ("front",), ("front", "front"), ("front", "front", "front")]
    expected = {(): (0, 0)}
    for face, (dx, dy) in [
        ("front", (1, 0)),
        ("right", (0, -1)),
        ("back", (-1, 0)),
        ("left", (0, 1)),
    ]:
        for i, rest in enumerate(limb):
            expected[(face, *rest)] = ((i + 1) * dx, (i + 1) * dy)
    assert cells == expected
    assert len(cells) == 17


def test_layout_upside_down_and_rotated_bricks():
    # core.front is a hinge rolled 90 and core.front.front a brick rolled 90 more: 180 in all,
    # so the brick is upside down and its left child turns right (-y), its right child left.
    body = parse("core{front: H(90)[B(90){left: H, right: B, front: B(90){front: H}}]}")
    assert layout(body) == {
        (): (0, 0),
        ("front",): (1, 0),
        ("front", "front"): (2, 0),
        ("front", "front", "left"): (2, -1),
        ("front", "front", "right"): (2, 1),
        ("front", "front", "front"): (3, 0),  # roll 270: its front is still level
        ("front", "front", "front", "front"): (4, 0),
    }
    # Headings turn at each side face: left of left of left points back at the start.
    assert layout(parse("core{back: B{left: B{left: B}}}")) == {
        (): (0, 0),
        ("back",): (-1, 0),
        ("back", "left"): (-1, -1),
        ("back", "left", "left"): (0, -1),
    }


def test_park_rolls_back_to_level():
    # park: core.back.front.front is H(90)->H(-90)->B: the brick's roll is 0 again.
    cells = layout(parse(ROBOTS["park"][0]))
    assert cells[("back", "front", "front")] == (-3, 0)
    assert cells[("back", "front", "front", "left")] == (-3, -1)  # heading -x, left is -y
    assert cells[("back", "front", "front", "right")] == (-3, 1)


# --- random bodies ------------------------------------------------------------------------

ROTATIONS = st.sampled_from([0, 0, 0, 90, -90, 180, 270, -180])


@st.composite
def parts(draw, depth: int) -> Module:
    """A random brick or hinge subtree, at most `depth` levels below it."""
    kind = draw(st.sampled_from(["brick", "hinge"]))
    faces = draw(st.permutations(FACES[kind]))
    count = 0 if depth == 0 else draw(st.integers(0, len(faces)))
    children = tuple((face, draw(parts(depth - 1))) for face in faces[:count])
    return Module(kind, draw(ROTATIONS), children)


def _is_valid(body: Module) -> bool:
    try:
        validate(body)
    except BodyError:
        return False
    return True


@st.composite
def bodies(draw) -> Module:
    """A random valid body (random trees filtered by validate)."""
    faces = draw(st.permutations(FACES["core"]))[: draw(st.integers(0, 4))]
    return Module("core", 0, tuple((face, draw(parts(3))) for face in faces))


valid_bodies = bodies().filter(_is_valid)


@settings(max_examples=150, deadline=None)
@given(valid_bodies)
def test_random_format_parse_round_trip(body):
    text = format(body)
    assert parse(text) == body
    assert parse(text.replace(", ", " ,\n").replace(": ", ":")) == body


@settings(max_examples=100, deadline=None)
@given(valid_bodies)
def test_random_dict_round_trip(body):
    assert from_dict(json.loads(json.dumps(to_dict(body)))) == body


@settings(max_examples=30, deadline=None)
@given(valid_bodies)
def test_random_file_round_trip(tmp_path_factory, body):
    path = tmp_path_factory.mktemp("robots") / "random.json"
    save(body, path)
    assert load(path) == body


# --- JSON forms ---------------------------------------------------------------------------


def test_to_dict_shape():
    assert to_dict(parse("core{left: H(90)}")) == {
        "kind": "core",
        "rotation": 0,
        "children": [{"face": "left", "module": {"kind": "hinge", "rotation": 90, "children": []}}],
    }
    assert from_dict({"kind": "core", "children": [{"face": "left", "module": {"kind": "brick"}}]})


@pytest.mark.parametrize(
    ("data", "path"),
    [
        ({"kind": "core", "children": [{"face": "left"}]}, ()),
        ({"kind": "core", "children": [{"face": "left", "module": {"rotation": 0}}]}, ("left",)),
        ({"kind": "core", "color": "red"}, ()),
        (
            {
                "kind": "core",
                "children": [{"face": "left", "module": {"kind": "brick", "rotation": 30}}],
            },
            ("left",),
        ),
    ],
)
def test_from_dict_errors(data, path):
    with pytest.raises(BodyError) as info:
        from_dict(data)
    assert info.value.path == path


def test_save_and_read(tmp_path):
    body = parse(ROBOTS["gecko"][0])
    path = tmp_path / "lizard.json"
    save(body, path, suite=True)
    record = read(path)
    assert (record.name, record.suite, record.body) == ("lizard", True, body)
    data = json.loads(path.read_text())
    assert data["notation"] == ROBOTS["gecko"][0]
    save(body, path, name="gecko")
    assert read(str(path)).name == "gecko" and not read(path).suite
    assert [p.name for p in tmp_path.iterdir()] == ["lizard.json"]  # no temp file left


def test_read_rejects_mismatched_notation(tmp_path):
    path = tmp_path / "bad.json"
    save(parse("core{front: B}"), path)
    data = json.loads(path.read_text())
    data["notation"] = "core{front: H}"
    path.write_text(json.dumps(data))
    with pytest.raises(BodyError, match="does not match"):
        read(path)


def test_save_refuses_an_invalid_body(tmp_path):
    with pytest.raises(BodyError):
        save(Module("core", 90), tmp_path / "bad.json")
    assert not list(tmp_path.iterdir())


def _chain(depth: int) -> str:
    """A core with a chain of `depth` hinges in compact notation."""
    return "core{front: " + "H[" * (depth - 1) + "H" + "]" * (depth - 1) + "}"


def test_a_body_as_deep_as_the_limit_is_parsed_laid_out_and_measured():
    from lsevo.robots.traits import traits

    body = parse(_chain(body_module.MAX_DEPTH))
    assert len(walk(body)) == body_module.MAX_DEPTH + 1
    assert layout(body)[("front",) * body_module.MAX_DEPTH] == (body_module.MAX_DEPTH, 0)
    assert traits(body)["size"] == body_module.MAX_DEPTH + 1
    assert parse(format(body)) == body and from_dict(to_dict(body)) == body


@pytest.mark.parametrize("depth", [body_module.MAX_DEPTH + 1, 500, 20_000])
def test_a_deeper_body_is_refused_with_the_limit_not_a_recursion_error(depth):
    with pytest.raises(BodyError, match="nested more than 100 modules deep"):
        parse(_chain(depth))
    deep = Module("hinge")
    for _ in range(depth - 1):
        deep = Module("hinge", 0, (("front", deep),))
    with pytest.raises(BodyError, match="nested more than 100 modules deep"):
        validate(Module("core", 0, (("front", deep),)))
    assert len(walk(Module("core", 0, (("front", deep),)))) == depth + 1  # walks any depth
    tree = {"kind": "hinge"}
    for _ in range(min(depth, 300) - 1):
        tree = {"kind": "hinge", "children": [{"face": "front", "module": tree}]}
    with pytest.raises(BodyError, match="nested more than 100 modules deep"):
        from_dict({"kind": "core", "children": [{"face": "front", "module": tree}]})


def test_a_parse_error_fits_on_one_line():
    with pytest.raises(BodyError) as caught:
        parse("core{front: H[B], back: X}")
    expected = "unknown module 'X' (expected core, H or B) (at core.back, column 25)"
    assert caught.value.line() == expected


def test_the_module_kinds_are_the_literals_values_and_have_faces():
    assert body_module.KINDS == typing.get_args(body_module.Kind) == ("core", "brick", "hinge")
    assert tuple(FACES) == body_module.KINDS
    with pytest.raises(BodyError, match="unknown module kind 'wheel'"):
        validate(Module("wheel"))
