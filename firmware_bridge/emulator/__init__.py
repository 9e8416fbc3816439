"""SIL hand emulator: a physical model of the RH56 behind a pty (or a CAN bus)."""

from firmware_bridge.emulator import rh56dfx
from firmware_bridge.emulator.can_server import CanEmulatorServer
from firmware_bridge.emulator.faults import FaultConfig, FaultInjector
from firmware_bridge.emulator.model import HandModel, HandModelParams
from firmware_bridge.emulator.server import EmulatorServer

__all__ = ["CanEmulatorServer", "EmulatorServer", "FaultConfig", "FaultInjector", "HandModel", "HandModelParams", "rh56dfx"]
