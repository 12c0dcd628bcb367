"""Episodes and datasets: format, scripted expert, generation, language annotations, LILA import."""
