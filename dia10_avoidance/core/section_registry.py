"""Node name -> configuration schema of its profile section."""

from __future__ import annotations

from .bag_config import BagPlayerConfig
from .bringup_config import BringupConfig
from .controller_config import ControllerConfig
from .io_config import HscBridgeConfig, MockNx100Config, MockRobotConfig
from .perception_config import CloudFilterConfig, DepthIngestConfig
from .sim_config import SimCameraConfig

SECTIONS: dict[str, type] = {
    'controller': ControllerConfig,
    'depth_ingest': DepthIngestConfig,
    'cloud_filter': CloudFilterConfig,
    'mock_robot': MockRobotConfig,
    'hsc_bridge': HscBridgeConfig,
    'mock_nx100': MockNx100Config,
    'bag_player': BagPlayerConfig,
    'sim_camera': SimCameraConfig,
    'bringup': BringupConfig,  # dia10-bringup, not a node: which nodes a profile starts
}
