"""Embedded robot descriptions (URDF package data), looked up by ``symmo.model.robot.ROBOTS``."""
