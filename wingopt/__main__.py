from wingopt.cli.main import app

app(prog_name="wingopt")
