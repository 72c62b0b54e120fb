from lerobot_sirius.cli import main

raise SystemExit(main())
