# limb-bcg: the two commands of the README. Both run scripts/setup.sh first, which installs
# what is missing into .venv and does nothing (in about a second) when all is in place.

.PHONY: setup demo test clean

setup:
	@scripts/setup.sh

demo: setup
	.venv/bin/bcg replay bags/representative --record out/replay --overwrite

test: setup
	.venv/bin/python -m pytest

clean:
	rm -rf build out .pytest_cache
