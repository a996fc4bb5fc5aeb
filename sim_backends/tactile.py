"""A robot's own contact sense: which of its links touch something that is not itself.

The H2R cell gives it to the UR3 + Allegro hand (the paper's link-collision,
hand-collision and grip-point contact flags). The skin holds the physics client id, its
robot's body id, link names and the simulation clock, nothing of the cell.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import pybullet as p


@dataclass(frozen=True)
class TactileReading:
    """What the robot's own skin feels: which of its links touch something, at ``t_s``.

    ``links``: names of the robot links in contact with anything that is not the robot;
    ``grip``: the grip pad is in contact (the paper's ``g``); ``palm``: a palm link is;
    ``arm``: an arm link is in contact (``c_link``); ``hand_other``: a hand part other than
    the palm/grip pad is in contact (``c_hand``); ``fingers``: number of distinct fingers
    (0-4, thumb included) touching.
    """

    t_s: float
    links: tuple[str, ...]
    grip: bool
    palm: bool
    arm: bool
    hand_other: bool
    fingers: int


# the Allegro hand's links by finger (index 0, middle 1, ring 2, thumb 3)
FINGER_OF_LINK = {
    **{f"link_{i}.0": 0 for i in range(0, 4)},
    "link_3.0_tip": 0,
    **{f"link_{i}.0": 1 for i in range(4, 8)},
    "link_7.0_tip": 1,
    **{f"link_{i}.0": 2 for i in range(8, 12)},
    "link_11.0_tip": 2,
    **{f"link_{i}.0": 3 for i in range(12, 16)},
    "link_15.0_tip": 3,
}


class TactileSkin:
    """Contact flags of one robot body from pybullet's contact points.

    Args:
        client: pybullet physics client id.
        body: the robot's body id.
        link_names: link name by pybullet link index (-1 = base).
        clock: returns the simulation time [s].
        arm_links: links that count as the arm (``arm``).
        palm_links: links that count as the palm (``palm``; not ``hand_other``).
        grip_link: the grip pad link (``grip``).
        base_link: the robot's base link (an arm link that is never ``hand_other``).
    """

    def __init__(
        self,
        *,
        client: int,
        body: int,
        link_names: dict[int, str],
        clock: Callable[[], float],
        arm_links: Iterable[str],
        palm_links: Iterable[str],
        grip_link: str = "grip_pad",
        base_link: str = "base_link",
    ) -> None:
        self._cid = client
        self._body = body
        self._names = dict(link_names)
        self._clock = clock
        self._palm = frozenset(palm_links)
        self._arm_only = frozenset(arm_links)
        self._arm = self._arm_only | {base_link, "ee_link"}
        self._grip = grip_link
        self._not_hand = self._palm | self._arm_only | {base_link}

    def read(self) -> TactileReading:
        """Which robot links touch anything else now."""
        names = self._names
        touched: set[str] = set()
        for c in p.getContactPoints(bodyA=self._body, physicsClientId=self._cid):
            if c[2] == self._body:
                continue
            touched.add(names.get(c[3], str(c[3])))
        links = tuple(sorted(touched))
        fingers = {FINGER_OF_LINK[n] for n in links if n in FINGER_OF_LINK}
        return TactileReading(
            t_s=self._clock(),
            links=links,
            grip=self._grip in touched,
            palm=bool(touched & self._palm),
            arm=bool(touched & self._arm),
            hand_other=bool(touched - self._not_hand),
            fingers=len(fingers),
        )
