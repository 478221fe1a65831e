"""`ehsvctl map`: seed Figure 6 pressure-flow maps (being written)."""
