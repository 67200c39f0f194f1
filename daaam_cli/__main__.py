from daaam_cli.cli.main import entry

if __name__ == "__main__":  # not when a spawned worker process imports the main module
    entry()
