"""adaptrack."""
