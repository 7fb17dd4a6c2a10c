"""The paper's open-loop results: its comparison table and its "Deformed Information" analysis."""
