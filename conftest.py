"""Root conftest: headless matplotlib for the tests and for every notebook kernel nbval starts."""

import os

os.environ["MPLBACKEND"] = "Agg"
