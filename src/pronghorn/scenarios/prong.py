"""placeholder"""
from pronghorn.scenarios.base import Scenario


class Prong(Scenario):
    name = "prong"


class Prong2(Scenario):
    name = "prong2"
