"""ACHORD NCDS: drop relay radios from the dispenser before the link is lost, without clashing."""
