from mocagen.cli import main

main()
