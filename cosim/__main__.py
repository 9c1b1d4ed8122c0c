"""`python -m cosim` runs the zts command line."""

from cosim.cli import entry

if __name__ == "__main__":  # importing the module (the API reference does) runs nothing
    entry()
