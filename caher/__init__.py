"""caher: TD3 from demonstrations with Curious and Aggressive Hindsight Experience Replay."""

__version__ = "0.1.0"


def _drop_adroit_notice() -> None:
    """gymnasium-robotics prints, on import, farama_notifications' notice for its version: the Adroit hand envs'
    rewards changed in 1.2.1 (caher uses none of them). That one notice is dropped from the table before anything
    imports gymnasium-robotics; any other notice, and every warning, is left as it is."""
    try:
        from farama_notifications import notifications
    except Exception:  # not installed: nothing to drop
        return
    table = notifications.get("gymnasium_robotics")
    if isinstance(table, dict):
        for version, text in list(table.items()):
            if isinstance(text, str) and text.startswith("AdroitHand"):
                del table[version]


_drop_adroit_notice()
