from rrnn.cli import main

main()
