"""Deck errors that name their real cause: one line, the key and what is wrong with it, before
anything is compiled (each of these was blamed on another key, or named none, before)."""

import pytest

import pdjax
from pdjax.scenes.deck import DeckError, parse_deck, read_deck
from test_decks import SMALL


@pytest.fixture
def nothing_compiled(monkeypatch):
    """The calibration is the first compiled work of a build: it must not be reached."""
    import pdjax.calibration.fit as fit
    calls = []
    monkeypatch.setattr(fit, "calibrated_constants", lambda *a, **k: calls.append(1) or (1.0, 1.0))
    yield
    assert not calls


def build_small(tmp_path, overrides):
    deck = tmp_path / "small.toml"
    deck.write_text(SMALL)
    return pdjax.load_deck(str(deck), overrides)


def one_line(err) -> str:
    msg = str(err.value)
    assert "\n" not in msg
    return msg


def test_a_binary_file_is_not_a_toml_deck(tmp_path):
    path = tmp_path / "results.toml"
    path.write_bytes(b"\x89HDF\r\n\x1a\n\x00\xff\xfe\x00binary")
    with pytest.raises(DeckError, match=r"^results\.toml: not a TOML deck: the file is not UTF-8 text") as err:
        read_deck(str(path))
    one_line(err)


def test_text_that_is_not_toml_is_not_a_toml_deck(tmp_path):
    path = tmp_path / "notes.toml"
    path.write_text("horizon: 2.5 mm\n")
    with pytest.raises(DeckError, match=r"^notes\.toml: not a TOML deck: "):
        read_deck(str(path))


def test_m_that_gives_an_odd_number_of_rows_under_a_mirror_names_m(tmp_path, nothing_compiled):
    """m = 4.3 divides the 0.04 m body into 43 rows: h does divide it, but the mirror line
    x2 = 0 then runs through a row of nodes (the stencil's half domain needs it between rows)."""
    with pytest.raises(DeckError, match=r"^small\.toml: m: the mirror line x2 = 0 m \(symmetry\.mirror_y\) must fall "
                                        r"between two rows of nodes.* even number of rows: m = 4\.3 gives h = "
                                        r"0\.000930233 m and 43 rows over 0\.04 m \(the nearest m that fit: 4\.2, 4\.4\)"):
        build_small(tmp_path, ["m=4.3"])


def test_m_whose_spacing_does_not_divide_the_body_suggests_one_that_does(tmp_path, nothing_compiled):
    with pytest.raises(DeckError, match=r"^small\.toml: m: the grid spacing .* must divide .*"
                                        r"\(the nearest m that fit: 4\.2, 4\.4\)"):
        build_small(tmp_path, ["m=4.25"])


def test_a_hole_covering_the_body_says_so(tmp_path, nothing_compiled):
    with pytest.raises(DeckError, match=r"^small\.toml: body\.holes\.0: the rectangle covers the body \[0, 0\.04\] x "
                                        r"\[-0\.02, 0\.02\] m: the holes remove every node$"):
        build_small(tmp_path, ['body.holes=[{ shape = "rectangle", x = [-1.0, 1.0], y = [-1.0, 1.0] }]'])
    with pytest.raises(DeckError, match=r"^small\.toml: body\.holes: together the holes remove every node"):
        build_small(tmp_path, ['body.holes=[{ shape = "rectangle", x = [-1.0, 0.021], y = [-1.0, 1.0] }, '
                               '{ shape = "disc", center = [0.04, 0.0], radius = 0.03 }]'])


@pytest.mark.parametrize("override,match", [
    ("run.fields=[]", r"^small\.toml: run\.fields: is empty: name at least one of "
                      r"\['u', 'v', 'damage', 'softening', 'failed'\]$"),
    ('run.fields=["u", "damage", "u"]', r"^small\.toml: run\.fields: names 'u' twice"),
    ("run.save_every=1e-5", r"^small\.toml: run\.save_every: 1e-05 s is longer than run\.t_end = 2e-06 s: the run "
                            r"would save no frame after t = 0"),
], ids=["fields-empty", "fields-twice", "save_every-past-t_end"])
def test_run_settings_are_refused_at_parse(override, match):
    with pytest.raises(DeckError, match=match):
        parse_deck(SMALL, "small.toml", [override])


OTHERS = [
    # found by --set of every key with a wrong type or value: (override, the error must match)
    # was "expected a list, got [...]" (the value is a list, of the wrong length)
    ("loads.0.region.x=[0.0, 0.01, 0.02]", r"loads\.0\.region\.x: expected a list of 2, got \[0\.0, 0\.01, 0\.02\]"),
    # was "loads.0.region: selects no node of the body"
    ("loads.0.region.x=[1.0, 2.0]", r"loads\.0\.region\.x: \[1\.0, 2\.0\] lies outside the body's x1 range \[0, 0\.04\] m"),
    # was "symmetry.mirror_y: the traction loads are not symmetric ..."
    ("loads.0.region.depth=2.0", r"loads\.0\.region\.depth: 2 m is deeper than the body \(0\.04 m from the top edge"),
    # was "symmetry.mirror_y: the traction loads are not symmetric" with no load named
    ("loads.1.value=[0.0, -1e6]", r"symmetry\.mirror_y: the traction loads are not symmetric about the mirror line "
                                  r"\(.*; loads\.0 'top', loads\.1 'bottom': their regions"),
    # was accepted (a NaN crack line: no crack-tip series)
    ("crack_line.y=nan", r"crack_line\.y: expected a finite number in m, got nan"),
    ("crack_line.y=0.5", r"crack_line\.y: 0\.5 m lies outside the body's x2 range \[-0\.02, 0\.02\] m"),
    ("crack_line.origin=-1.0", r"crack_line\.origin: -1 m lies outside the body's x1 range \[0, 0\.04\] m"),
    # was "symmetry.mirror_y: ... not symmetric ... (its centre line is 0.23 m, 500 rows)"
    ("body.height=0.5", r"symmetry\.mirror_y: the body \[-0\.02, 0\.48\] m in x2 \(body\.origin, body\.height\) is not "
                        r"symmetric about x2 = 0 m \(its centre line is 0\.23 m\)$"),
    # was accepted (calibrated constants for E = 1e300 Pa)
    ("material.E=1e300", r"material\.E: 1e\+300 Pa is implausibly large"),
]


@pytest.mark.parametrize("override,match", OTHERS, ids=[o[0] for o in OTHERS])
def test_other_keys_name_their_cause(tmp_path, override, match, nothing_compiled):
    with pytest.raises(DeckError, match=r"^small\.toml: " + match) as err:
        build_small(tmp_path, [override])
    one_line(err)


@pytest.mark.parametrize("override", ["body.width=1e300", "m=1e300"])
def test_a_body_or_m_past_memory_is_a_resource_error(tmp_path, override, nothing_compiled):
    """Was "m: Maximum allowed dimension exceeded (h = horizon / m)", numpy's words."""
    from pdjax.dynamics.resources import ResourceError
    with pytest.raises(ResourceError, match=r"^small\.toml: horizon, m: the scene needs about .* of memory but"):
        build_small(tmp_path, [override])
