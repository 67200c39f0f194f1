from daaam_cli.cli.main import entry

entry()
