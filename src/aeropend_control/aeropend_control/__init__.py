"""H-infinity and switched-integral controllers, reference profiles, metrics, scenario runner and the aeropend CLI."""
