"""Pictures: the static plot (matplotlib) and the interactive viewer (plotly)."""
