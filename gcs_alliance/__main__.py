from gcs_alliance.cli import main

raise SystemExit(main())
