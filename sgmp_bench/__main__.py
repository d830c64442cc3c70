import sys

from sgmp_bench.cli import main

sys.exit(main())
