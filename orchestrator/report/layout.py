"""What the study report shows: the paper's configurations, sections, figures and their wording.

The constants name the responses of the paper preset (``quantity:location``), the curves of each of
the paper's figures (:class:`Series`, :class:`FigureSpec`) and the files the report writes. The
published values of Tables 4 and 5 live with the paper's other data in
:mod:`trainbridge.models.presets.paper`.
"""
from __future__ import annotations

from dataclasses import dataclass

# the published values the report prints beside ours, under the report's names
from trainbridge.models.presets.paper import TABLE4_MAX_IMPACT as TABLE4_PAPER
from trainbridge.models.presets.paper import TABLE5_MAX_IMPACT as TABLE5_PAPER

METHOD_ORDER = ("coupled", "iterative", "explicit")
CASES = (1, 2, 3)
REFERENCE_MODEL = "car_10dof"
MISSING = "—"
SEPARATION_MARK = "†"
PAPER = ("Au, F.T.K., Wang, J.J. & Cheung, Y.K. (2001). Impact study of cable-stayed bridge under "
         "railway traffic using various models. Journal of Sound and Vibration.")

#: tower sections of the paper preset: our location name -> the paper's section name (Tower C)
TOWER_SECTIONS = {"R": "R", "S_tower": "S"}
#: deck sections of the paper in order along the bridge (Figure 4)
DECK_ORDER = ("G", "H", "B", "S", "M")
SIDE_SPAN = ("moment:G", "moment:B", "moment:H")
MAIN_SPAN = ("moment:S", "moment:M")
TOWER = ("moment:R", "moment:S_tower")
SHORT_CABLES = ("tension:cable22", "tension:cable23")

TRAIN_LABELS = {"paper": "locomotive + 7 carriages", "locomotive": "solitary locomotive"}

#: responses of Figures 14-17 (effect of train model)
MODEL_RESPONSES = ("moment:G", "moment:H", "moment:R", "tension:cable22")

#: matplotlib marker -> the symbol of the paper's captions
SYMBOLS = {"s": "□", "^": "△", "o": "○", "D": "◇", "x": "×"}
METHOD_MARKERS = {"coupled": "o", "iterative": "s", "explicit": "^"}


# ----------------------------------------------------------------------------- configurations
@dataclass(frozen=True)
class Series:
    """One curve of a figure: a fixed damping case, train and model, drawn with a legend entry.

    Attributes
    ----------
    label : str
        Legend text (the paper's caption wording).
    marker : str
        Matplotlib marker (the paper's symbol, see :data:`SYMBOLS`).
    case : int
        Damping case 1, 2 or 3.
    train : str
        ``paper`` (locomotive + 7 carriages) or ``locomotive``.
    model : str
        Train model name.
    """

    label: str
    marker: str
    case: int
    train: str
    model: str


CASE_SERIES = tuple(Series(f"damping case {c}", m, c, "paper", REFERENCE_MODEL) for c, m in zip(CASES, "s^o"))
TRAIN_SERIES = (Series("train", "^", 2, "paper", REFERENCE_MODEL),
                Series("solitary locomotive", "o", 2, "locomotive", REFERENCE_MODEL))
MODEL_SERIES = (
    Series("train", "o", 2, "paper", REFERENCE_MODEL),
    Series("4-axle moving force", "s", 2, "paper", "moving_force_4axle"),
    Series("4-axle moving mass", "D", 2, "paper", "moving_mass_4axle"),
    Series("4-axle 2-d.o.f. vehicles", "x", 2, "paper", "sprung_4axle"),
    Series("2-axle 2-d.o.f. vehicles", "^", 2, "paper", "sprung_2axle"),
)


@dataclass(frozen=True)
class FigureSpec:
    """One of the paper's figures of impact factor against speed."""

    number: int
    response: str
    series: tuple[Series, ...]
    prefix: str
    setting: str

    @property
    def file(self) -> str:
        """PNG file name, e.g. ``fig05.png``."""
        return f"fig{self.number:02d}.png"


_BY_CASE = "locomotive + 7 carriages, 10-DOF car model"
_BY_TRAIN = "damping case 2, 10-DOF car model"
_BY_MODEL = "damping case 2, locomotive + 7 carriages"
_TRAIN_PREFIX = "Comparison between a train and a solitary locomotive: "
_MODEL_PREFIX = "Comparison of various train models: "
FIGURES = (
    FigureSpec(5, "moment:G", CASE_SERIES, "", _BY_CASE),
    FigureSpec(6, "moment:R", CASE_SERIES, "", _BY_CASE),
    FigureSpec(7, "tension:cable22", CASE_SERIES, "", _BY_CASE),
    FigureSpec(8, "deflection:M", CASE_SERIES, "", _BY_CASE),
    FigureSpec(9, "moment:H", TRAIN_SERIES, _TRAIN_PREFIX, _BY_TRAIN),
    FigureSpec(10, "moment:R", TRAIN_SERIES, _TRAIN_PREFIX, _BY_TRAIN),
    FigureSpec(11, "tension:cable23", TRAIN_SERIES, _TRAIN_PREFIX, _BY_TRAIN),
    FigureSpec(12, "deflection:M", TRAIN_SERIES, _TRAIN_PREFIX, _BY_TRAIN),
    FigureSpec(14, "moment:G", MODEL_SERIES, _MODEL_PREFIX, _BY_MODEL),
    FigureSpec(15, "moment:H", MODEL_SERIES, _MODEL_PREFIX, _BY_MODEL),
    FigureSpec(16, "moment:R", MODEL_SERIES, _MODEL_PREFIX, _BY_MODEL),
    FigureSpec(17, "tension:cable22", MODEL_SERIES, _MODEL_PREFIX, _BY_MODEL),
)
ALONG_FILE = "impact_along_deck.png"
METHODS_FILE = "fig_methods.png"
METHODS_TABLE = "table_methods"


def describe(key: str, capital: bool = False) -> str:
    """The paper's wording of a response key, e.g. ``moment:R`` -> "bending moment at Section R of Tower C".

    Parameters
    ----------
    key : str
        Response key ``quantity:location``.
    capital : bool
        Capitalise the first letter (for table rows).

    Returns
    -------
    str
    """
    q, _, loc = key.partition(":")
    if q == "tension" and loc.startswith("cable"):
        text = f"tension in Cable {loc[len('cable'):]}"
    else:
        noun = {"moment": "bending moment", "shear": "shear force", "axial": "axial force"}.get(q, q)
        where = f"Section {TOWER_SECTIONS[loc]} of Tower C" if loc in TOWER_SECTIONS else f"Section {loc} of deck"
        text = f"{noun} at {where}"
    return text[:1].upper() + text[1:] if capital else text
