"""Ground-station clients over MAVLink and Zenoh: missions, flying, commands, watchers."""
