"""The block contract, re-exported for the co-simulation side (defined in zts_fmu.contract)."""

from zts_fmu.contract import Block, Port, StepStatus

__all__ = ["Block", "Port", "StepStatus"]
