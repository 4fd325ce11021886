"""``python -m twoarm_mj`` is ``twoarm-mj``."""

from twoarm_mj.cli import app

app(prog_name="twoarm-mj")
